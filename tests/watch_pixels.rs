//! WatchJob with pixels sends the rows as the PNG holds them: `RowBlock.rgb8` is the 8-bit
//! bytes of the local render, row for row, the same whichever encoding workers send
//! results in (`serve --results`).

mod common;
use common::*;
use octofarm_proto::v1;
use octofarm_shared::{Renderer, image_out, nff};
use std::time::Duration;
use tokio_stream::StreamExt;

/// Every finished row of `job_id`, from one WatchJob with pixels opened once it is
/// final: its first message holds them all.
async fn watched_rows(client: &mut JobClient, job_id: u64) -> Vec<v1::RowBlock> {
    let mut stream = client
        .watch_job(v1::WatchJobRequest {
            job_id,
            include_pixels: true,
        })
        .await
        .expect("watch")
        .into_inner();
    let first = tokio::time::timeout(TIMEOUT, stream.next())
        .await
        .expect("the first message came in time")
        .expect("a first message")
        .expect("watch message");
    first.rows
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn watched_rows_are_the_pngs_bytes_for_every_result_encoding() {
    // Proves: for 8-bit LZ4, plain 8-bit and float results, the watched rows of a finished
    // job cover the image once and are exactly the 8-bit bytes of the local render.
    let path = scene("spd/balls-2.nff");
    let settings = sized(32, 12);
    let renderer = Renderer::new(nff::load(&path).unwrap(), &settings).unwrap();
    let want = image_out::to_rgb8(&renderer.render_rows(0..12).pixels);
    let row_bytes = 32 * 3;
    for results in [
        v1::PixelEncoding::Rgb8Lz4,
        v1::PixelEncoding::Rgb8,
        v1::PixelEncoding::F32,
    ] {
        let config = octofarm_master::MasterConfig {
            results,
            ..test_config(Duration::from_secs(10))
        };
        let master = Master::start(config).await;
        let mut client = master.client().await;
        let worker = Worker::start(&master.url, "w", 1);
        let job = submit(&mut client, &path, &settings).await;
        let done = wait_final(&mut client, job).await;
        assert_eq!(done.state(), v1::JobState::Finished, "{results:?}");
        let rows = watched_rows(&mut client, job).await;
        let mut got = vec![None; 12];
        for b in &rows {
            assert_eq!(
                b.rgb8.len(),
                (b.y1 - b.y0) as usize * row_bytes,
                "{results:?}: block {}..{}",
                b.y0,
                b.y1
            );
            for (i, y) in (b.y0..b.y1).enumerate() {
                assert!(got[y as usize].is_none(), "{results:?}: row {y} twice");
                got[y as usize] = Some(b.rgb8[i * row_bytes..(i + 1) * row_bytes].to_vec());
            }
        }
        let got: Vec<u8> = got
            .into_iter()
            .enumerate()
            .flat_map(|(y, r)| r.unwrap_or_else(|| panic!("{results:?}: row {y} missing")))
            .collect();
        assert!(
            got == want,
            "{results:?}: watched rows differ from the local render"
        );
        worker.stop().await;
        master.stop().await;
    }
}
