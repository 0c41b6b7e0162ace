//! The web dashboard in a real browser: headless Chromium on a live farm.

mod common;
mod web;
use common::*;
use octofarm_proto::v1;
use serde_json::Value;
use std::path::Path;
use web::*;

/// The token the test master wants on every HTTP route.
const TOKEN: &str = "dash-board-token";

/// FNV-1a over RGB bytes: the canvas and the PNG must hash alike.
fn fnv(bytes: impl Iterator<Item = u8>) -> u64 {
    bytes.fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Lease one task for the hand-played worker `id` (a job must be waiting for one).
async fn lease_one(w: &mut WorkerClient, id: u64) -> v1::Task {
    let lease = w
        .lease_task(v1::LeaseTaskRequest {
            worker_id: id,
            wait_us: 5_000_000,
            max_rows: 0,
        })
        .await
        .unwrap()
        .into_inner();
    match leased(lease).into_iter().next() {
        Some(t) => t,
        None => panic!("no task to hold"),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_dashboard_shows_the_farm_at_work() {
    // Proves: the HTTP routes want the token; a submitted job appears in the job list; its
    // page's preview grows row by row as workers finish them (pushed, the page never polls)
    // and ends equal to the finished PNG, with rows, rate and a PNG link; the farm page lists
    // the workers; the page's Cancel button cancels a running job. Saves a screenshot.
    let Some(bin) = chromium() else {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but Chromium is missing: .ci/run installs it (apt-get install chromium)"
        );
        eprintln!("SKIPPED: no chromium on PATH (apt-get install chromium)");
        return;
    };
    // Leases last the longest wait: a task held on purpose must not expire meanwhile.
    let (config, http) = with_http(test_config(TIMEOUT), Some(TOKEN));
    let master = Master::start(config).await;
    let base = format!("http://{http}");
    let mut client = master.client().await;

    // The token guards every route; header and query both work.
    let auth = tokio::task::spawn_blocking(move || {
        let bearer = format!("Authorization: Bearer {TOKEN}");
        (
            get(http, "/", &[]).status,
            get(http, "/metrics", &["Authorization: Bearer wrong"]).status,
            get(http, "/metrics", &[&bearer]).status,
            get(http, &format!("/?token={TOKEN}"), &[]),
        )
    })
    .await
    .unwrap();
    assert_eq!((auth.0, auth.1, auth.2), (401, 401, 200));
    // ?token= sets the cookie and redirects to the URL without the token.
    assert_eq!(auth.3.status, 303);
    assert_eq!(auth.3.header("location"), Some("/"));
    assert!(
        auth.3
            .header("set-cookie")
            .is_some_and(|c| c.contains("SameSite=Strict"))
    );

    // A job no worker takes yet: the page shows it queued, with nothing drawn.
    let path = scene("spd/balls-3.nff");
    let (w, h) = (384u32, 288u32);
    let job = submit(&mut client, &path, &sized(w, h)).await;

    let (tx_workers, rx_workers) = tokio::sync::oneshot::channel::<()>();
    let (tx_partial, rx_partial) = tokio::sync::oneshot::channel::<()>();
    let (tx_running, rx_running) = tokio::sync::oneshot::channel::<()>();
    let driver = {
        let base = base.clone();
        tokio::task::spawn_blocking(move || {
            let mut b = Browser::start(&bin);
            b.goto(&format!("{base}/?token={TOKEN}"));
            b.wait_for(
                &format!("document.querySelector('#jobs tr[data-job=\"{job}\"]')"),
                TIMEOUT,
                "the job in the job list",
            );
            b.goto(&format!("{base}/jobs/{job}"));
            b.wait_for(
                "window.octofarm && octofarm.page === 'job' && octofarm.messages >= 1",
                TIMEOUT,
                "the job page's first message",
            );
            assert_eq!(b.eval("octofarm.job.state"), "queued");
            assert_eq!(b.eval("octofarm.rowsDrawn"), 0);
            // Now the workers start; the page follows. While one task is held (below),
            // the job cannot finish: the page shows a part of the image first.
            tx_workers.send(()).unwrap();
            b.wait_for(
                "octofarm.rowsDrawn > 0",
                TIMEOUT,
                "the first rows on the page",
            );
            tx_partial.send(()).unwrap();
            b.wait_for(
                "octofarm.done === true",
                TIMEOUT,
                "the job to finish on the page",
            );
            let history: Vec<u64> = serde_json::from_value(b.eval("octofarm.history")).unwrap();
            let canvas_hash = b.eval(
                "(() => { const c = document.getElementById('preview'); \
                  const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; \
                  let h = 0xcbf29ce484222325n; const p = 0x100000001b3n, m = (1n << 64n) - 1n; \
                  for (let i = 0; i < d.length; i++) { if (i % 4 === 3) continue; \
                    h = ((h ^ BigInt(d[i])) * p) & m; } return h.toString(); })()",
            );
            let facts = b.eval(
                "({state: document.getElementById('state').textContent, \
                   rows: document.getElementById('rows').textContent, \
                   rate: document.getElementById('rate').textContent, \
                   png: (document.getElementById('png') || {}).href || null, \
                   size: [document.getElementById('preview').width, document.getElementById('preview').height]})",
            );
            let shot = b.screenshot();

            // The farm page lists the three workers.
            b.goto(&format!("{base}/farm"));
            b.wait_for(
                "document.querySelectorAll('#workers tr[data-worker]').length === 3",
                TIMEOUT,
                "three workers on the farm page",
            );
            let farm_text = b.eval("document.getElementById('workers').innerText");

            // Cancel from the page: a job held running (below).
            let (tx_big, rx_big) = std::sync::mpsc::channel::<u64>();
            tx_running.send(()).unwrap();
            let _ = &tx_big;
            (history, canvas_hash, facts, shot, farm_text, b, rx_big)
        })
    };

    tokio::time::timeout(TIMEOUT, rx_workers)
        .await
        .expect("the page saw the queued job")
        .expect("browser driver alive");
    // A hand-played worker leases the first task and holds it while the workers render the
    // rest, until the page has drawn rows: a partial preview however fast this machine is.
    let mut hand = master.worker_client().await;
    let holder = register(&mut hand, "web-hold").await;
    let held = lease_one(&mut hand, holder).await;
    let workers = [
        Worker::start(&master.url, "web-a", 1),
        Worker::start(&master.url, "web-b", 1),
    ];
    tokio::time::timeout(TIMEOUT, rx_partial)
        .await
        .expect("the page drew the first rows in time")
        .expect("browser driver alive");
    hand.release_task(v1::ReleaseTaskRequest {
        worker_id: holder,
        lease_id: held.lease_id,
        reason: v1::ReleaseReason::Returned as i32,
        message: String::new(),
    })
    .await
    .unwrap();
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    tokio::time::timeout(TIMEOUT, rx_running)
        .await
        .expect("the browser checks came in time")
        .expect("browser driver alive");
    let (history, canvas_hash, facts, shot, farm_text, mut browser, _rx) =
        driver.await.expect("browser driver");

    // The preview grew: more than one step between nothing and every row, never shrinking.
    assert_eq!(history.first(), Some(&0), "{history:?}");
    assert_eq!(history.last(), Some(&u64::from(h)), "{history:?}");
    assert!(history.windows(2).all(|p| p[0] <= p[1]), "{history:?}");
    assert!(
        history.iter().any(|&r| r > 0 && r < u64::from(h)),
        "the preview showed a part of the image before the end: {history:?}"
    );
    // The page's canvas is the finished PNG, pixel for pixel.
    let png = fetch(&mut client, job).await;
    let img = image::load_from_memory(&png).unwrap().to_rgb8();
    assert_eq!(
        canvas_hash,
        Value::String(fnv(img.as_raw().iter().copied()).to_string())
    );
    assert_eq!(facts["state"], "finished");
    assert_eq!(facts["rows"], format!("{h} / {h}"));
    assert!(
        facts["rate"].as_str().unwrap().ends_with("rows/s"),
        "{facts}"
    );
    assert!(
        facts["png"]
            .as_str()
            .unwrap()
            .ends_with(&format!("/jobs/{job}/image.png"))
    );
    assert_eq!(facts["size"], serde_json::json!([w, h]));
    for name in ["web-a", "web-b", "web-hold"] {
        assert!(farm_text.as_str().unwrap().contains(name), "{farm_text}");
    }

    let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dashboard.png");
    std::fs::write(&out, &shot).unwrap();
    if std::env::var_os("OCTOFARM_UPDATE_SCREENSHOT").is_some() {
        std::fs::write(
            Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/dashboard.png"),
            &shot,
        )
        .unwrap();
    }
    eprintln!("screenshot: {}", out.display());

    // Cancel from the page. The workers stop first, and a hand-played worker leases a task
    // of the new job and holds it: the job is running, and stays so until the click, however
    // fast this machine renders (a big job left to the workers could finish first).
    for w in workers {
        w.stop().await;
    }
    let big = submit(&mut client, &scene("spd/balls-2.nff"), &sized(32, 8)).await;
    lease_one(&mut hand, holder).await;
    let running = wait_for(&mut client, big, |j| j.state() == v1::JobState::Running).await;
    assert_eq!(running.state(), v1::JobState::Running);
    let base2 = base.clone();
    let browser = tokio::task::spawn_blocking(move || {
        browser.goto(&format!("{base2}/jobs/{big}"));
        browser.wait_for(
            "window.octofarm && octofarm.job && octofarm.job.state === 'running'",
            TIMEOUT,
            "the big job running on its page",
        );
        browser.eval("document.getElementById('cancel').click(), true");
        browser.wait_for(
            "window.octofarm && octofarm.job && octofarm.job.state === 'cancelled' && \
             document.getElementById('cancel').disabled",
            TIMEOUT,
            "the page to show the job cancelled",
        );
        browser
    })
    .await
    .expect("cancel in the browser");
    let after = client
        .get_job(v1::GetJobRequest { job_id: big })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(after.state(), v1::JobState::Cancelled);
    drop(browser);
    master.stop().await;
}
