//! `submit --wait -o OUT.png` ends its summary with the file it wrote here, and does not
//! print the path of the image on the master's disk as if it were the user's; without
//! `-o` the summary says where the image stays on the master and how to fetch it.
//! A master with a data directory and one worker run in this process on 127.0.0.1:0.

use std::process::Command;
use tokio::sync::oneshot;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn submit_wait_says_which_file_it_wrote() {
    let dir = std::env::temp_dir().join(format!("octofarm-submit-{}", std::process::id()));
    let data = dir.join("master-data");
    std::fs::create_dir_all(&dir).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let (stop_master, master_stopped) = oneshot::channel::<()>();
    let config = octofarm_master::MasterConfig {
        data_dir: Some(data.clone()),
        ..octofarm_master::MasterConfig::default()
    };
    let master = tokio::spawn(octofarm_master::run(config, listener, async {
        let _ = master_stopped.await;
    }));
    let (stop_worker, worker_stopped) = oneshot::channel::<()>();
    let worker = tokio::spawn(octofarm_worker::run(
        octofarm_worker::WorkerConfig {
            threads: 1,
            ..octofarm_worker::WorkerConfig::new(&url)
        },
        async {
            let _ = worker_stopped.await;
        },
    ));

    let scene = format!("{}/../scenes/thesis/image1.nff", env!("CARGO_MANIFEST_DIR"));
    let out = dir.join("out.png");
    let submit = |extra: Vec<String>| {
        let (url, scene) = (url.clone(), scene.clone());
        tokio::task::spawn_blocking(move || {
            Command::new(env!("CARGO_BIN_EXE_octofarm"))
                .args([
                    "submit", "--master", &url, "--size", "16x12", "--wait", "-q",
                ])
                .args(extra)
                .arg(&scene)
                .output()
                .unwrap()
        })
    };
    let with_out = submit(vec!["-o".into(), out.display().to_string()])
        .await
        .unwrap();
    let without = submit(Vec::new()).await.unwrap();

    let _ = stop_worker.send(());
    worker.await.unwrap().unwrap();
    let _ = stop_master.send(());
    master.await.unwrap().unwrap();

    let text = String::from_utf8_lossy(&with_out.stdout);
    assert!(
        with_out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&with_out.stderr)
    );
    let written = std::fs::metadata(&out).unwrap().len();
    let last = text.lines().last().unwrap_or_default();
    assert_eq!(last, format!("wrote {} ({written} bytes)", out.display()));
    assert!(!text.contains(&*data.to_string_lossy()), "{text}");
    assert_eq!(image::open(&out).unwrap().to_rgb8().dimensions(), (16, 12));

    let text = String::from_utf8_lossy(&without.stdout);
    assert!(without.status.success(), "{text}");
    let last = text.lines().last().unwrap_or_default();
    assert!(
        last.starts_with(&format!("image on the master: {}", data.display()))
            && last.contains("octofarm fetch"),
        "{text}"
    );
}
