//! Forged and hostile requests are refused with the documented code and leave the image
//! exactly the local render: non-finite or negative pixels, wrong lengths, another worker's
//! lease, unknown workers, jobs, leases and scenes, names and images over the limits.

mod common;
use common::*;
use octofarm_proto::convert::{encode_pixels, pixels_to_wire};
use octofarm_proto::v1;
use octofarm_shared::{Renderer, nff};
use std::time::Duration;
use tokio_stream::StreamExt;
use tonic::Code;

use common::complete_request as complete;

/// A master with one job and two hand-played workers `a` and `b` (registered, nothing
/// leased), and a local renderer of the job for honest pixels.
struct Forger {
    master: Master,
    client: JobClient,
    job: u64,
    w: WorkerClient,
    a: u64,
    b: u64,
    renderer: Renderer,
}

impl Forger {
    async fn start(path: &std::path::Path, settings: &octofarm_shared::RenderSettings) -> Self {
        let master = Master::start(test_config(Duration::from_secs(10))).await;
        let mut client = master.client().await;
        let job = submit(&mut client, path, settings).await;
        let mut w = master.worker_client().await;
        let (a, b) = (register(&mut w, "a").await, register(&mut w, "b").await);
        let renderer = Renderer::new(nff::load(path).unwrap(), settings).unwrap();
        Forger {
            master,
            client,
            job,
            w,
            a,
            b,
            renderer,
        }
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_results_are_refused_and_the_image_is_unaffected() {
    // Proves: NaN, +inf, -inf and negative values, one pixel too many, another worker's
    // lease with plausible pixels and an unknown worker are each refused (INVALID_ARGUMENT,
    // PERMISSION_DENIED, NOT_FOUND) without counting a row, and so are packed 8-bit results
    // of the wrong size, bad LZ4, both forms at once and an unknown encoding; honest
    // results, half of them packed, then finish a byte-identical image.
    let path = scene("spd/balls-2.nff");
    let settings = sized(24, 6);
    let Forger {
        master,
        mut client,
        job,
        mut w,
        a,
        b,
        renderer,
    } = Forger::start(&path, &settings).await;
    let mut forged_tried = 0;
    loop {
        let resp = w
            .lease_task(v1::LeaseTaskRequest {
                worker_id: a,
                wait_us: 0,
                max_rows: 0,
            })
            .await
            .unwrap()
            .into_inner();
        let Some(task) = leased(resp).into_iter().next() else {
            break;
        };
        let good = pixels_to_wire(&renderer.render_rows(task.y0..task.y1).pixels);
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0] {
            let mut px = good.clone();
            px[good.len() / 2] = bad;
            let e = w
                .complete_task(complete(a, task.lease_id, px))
                .await
                .unwrap_err();
            assert_eq!(e.code(), Code::InvalidArgument, "{bad}: {e:?}");
            forged_tried += 1;
        }
        let mut long = good.clone();
        long.extend([0.0; 3]);
        let e = w
            .complete_task(complete(a, task.lease_id, long))
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
        let e = w
            .complete_task(complete(b, task.lease_id, vec![0.5; good.len()]))
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
        let e = w
            .complete_task(complete(u64::MAX, task.lease_id, good.clone()))
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::NotFound, "{e:?}");
        let e = w
            .release_task(v1::ReleaseTaskRequest {
                worker_id: b,
                lease_id: task.lease_id,
                reason: v1::ReleaseReason::Failed as i32,
                message: "x".repeat(1 << 20),
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
        forged_tried += 4;
        // Packed (8-bit) forgeries: short, LZ4 garbage, LZ4 of the wrong size, both
        // forms at once, an unknown encoding.
        let block = renderer.render_rows(task.y0..task.y1).pixels;
        let (_, rgb8) = encode_pixels(&block, v1::PixelEncoding::Rgb8);
        let (_, lz) = encode_pixels(&block[1..], v1::PixelEncoding::Rgb8Lz4);
        let packed = |encoding: v1::PixelEncoding, packed: Vec<u8>, floats: Vec<f32>| {
            v1::CompleteTaskRequest {
                encoding: encoding as i32,
                packed,
                ..complete(a, task.lease_id, floats)
            }
        };
        for req in [
            packed(v1::PixelEncoding::Rgb8, rgb8[1..].to_vec(), vec![]),
            packed(v1::PixelEncoding::Rgb8Lz4, vec![0xf0; 64], vec![]),
            packed(v1::PixelEncoding::Rgb8Lz4, lz, vec![]),
            packed(v1::PixelEncoding::Rgb8, rgb8.clone(), good.clone()),
            v1::CompleteTaskRequest {
                encoding: 99,
                ..packed(v1::PixelEncoding::Rgb8, rgb8.clone(), vec![])
            },
        ] {
            let e = w.complete_task(req).await.unwrap_err();
            assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
            forged_tried += 1;
        }
        let rows_before = client
            .get_job(v1::GetJobRequest { job_id: job })
            .await
            .unwrap()
            .into_inner()
            .rows_done;
        assert_eq!(rows_before, task.y0, "refused results counted no rows");
        // Honest results, alternately as floats and as 8-bit LZ4: the same image.
        let honest = if task.y0 % 2 == 0 {
            complete(a, task.lease_id, good)
        } else {
            let (_, lz) = encode_pixels(&block, v1::PixelEncoding::Rgb8Lz4);
            packed(v1::PixelEncoding::Rgb8Lz4, lz, vec![])
        };
        let ok = w.complete_task(honest).await.unwrap().into_inner();
        assert!(ok.accepted, "{ok:?}");
    }
    assert_eq!(forged_tried, 6 * 13);
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    assert!(
        fetch(&mut client, job).await == local_png(&path, &settings),
        "image unaffected"
    );
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn unknown_ids_are_not_found_and_limits_are_enforced() {
    // Proves: every RPC that names a job, worker, lease or scene answers NOT_FOUND for one
    // the master never issued; over-long names, an image over the pixel limit, too many
    // threads and a heartbeat with too many leases are INVALID_ARGUMENT; nothing is queued.
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let mut w = master.worker_client().await;
    let nope = 424_242;
    let codes = [
        client
            .get_job(v1::GetJobRequest { job_id: nope })
            .await
            .map(|_| ()),
        client
            .cancel_job(v1::CancelJobRequest { job_id: nope })
            .await
            .map(|_| ()),
        client
            .watch_job(v1::WatchJobRequest {
                job_id: nope,
                include_pixels: true,
            })
            .await
            .map(|_| ()),
        match client
            .fetch_image(v1::FetchImageRequest { job_id: nope })
            .await
        {
            Ok(s) => s.into_inner().next().await.unwrap().map(|_| ()),
            Err(e) => Err(e),
        },
        w.fetch_scene(v1::FetchSceneRequest {
            scene_hash: "0000-0".into(),
        })
        .await
        .map(|_| ()),
        w.lease_task(v1::LeaseTaskRequest {
            worker_id: nope,
            wait_us: 0,
            max_rows: 0,
        })
        .await
        .map(|_| ()),
        w.heartbeat(v1::HeartbeatRequest {
            worker_id: nope,
            lease_ids: vec![1],
        })
        .await
        .map(|_| ()),
        w.complete_task(complete(nope, nope, vec![]))
            .await
            .map(|_| ()),
        w.release_task(v1::ReleaseTaskRequest {
            worker_id: nope,
            lease_id: nope,
            ..Default::default()
        })
        .await
        .map(|_| ()),
    ];
    for (i, r) in codes.into_iter().enumerate() {
        assert_eq!(r.unwrap_err().code(), Code::NotFound, "call {i}");
    }
    let worker = w
        .register(v1::RegisterRequest {
            name: "ok".into(),
            threads: 1,
            version: String::new(),
            pid: 0,
        })
        .await
        .unwrap()
        .into_inner()
        .worker_id;
    let e = w
        .release_task(v1::ReleaseTaskRequest {
            worker_id: worker,
            lease_id: nope,
            ..Default::default()
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::NotFound, "unknown lease of a known worker");

    let scene = std::fs::read(scene("spd/balls-2.nff")).unwrap();
    let bad_submits = [
        v1::SubmitJobRequest {
            scene: scene.clone(),
            scene_name: "n".repeat(5000),
            ..Default::default()
        },
        v1::SubmitJobRequest {
            scene: scene.clone(),
            settings: Some((&sized(8192, 8192)).into()),
            ..Default::default()
        },
        v1::SubmitJobRequest {
            scene: scene.clone(),
            scene_name: "a\nb".into(),
            ..Default::default()
        },
    ];
    for (i, req) in bad_submits.into_iter().enumerate() {
        let e = client.submit_job(req).await.unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "submit {i}: {e:?}");
    }
    for (name, threads) in [("x".repeat(5000), 1), ("ok".into(), 1_000_000)] {
        let e = w
            .register(v1::RegisterRequest {
                name,
                threads,
                version: String::new(),
                pid: 0,
            })
            .await
            .unwrap_err();
        assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    }
    let e = w
        .heartbeat(v1::HeartbeatRequest {
            worker_id: worker,
            lease_ids: (0..100_000).collect(),
        })
        .await
        .unwrap_err();
    assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
    let list = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert!(list.jobs.is_empty(), "nothing queued");
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn forged_runs_are_refused_whole_and_honest_runs_go_in() {
    // Proves: a run of leases handed in with a gap, a repeated lease, another worker's
    // lease or pixels for fewer rows is refused as a whole (INVALID_ARGUMENT,
    // PERMISSION_DENIED) without a row counted; leased runs are consecutive one-row tasks;
    // the honest run, packed, is accepted task by task and leases the next run; the image
    // is then byte-identical to the local render.
    let path = scene("spd/balls-2.nff");
    // 256 rows, one other worker: runs of up to 256 / 16 = 16 rows.
    let settings = sized(16, 256);
    let Forger {
        master,
        mut client,
        job,
        mut w,
        a,
        b,
        renderer,
    } = Forger::start(&path, &settings).await;
    let lease = |worker: u64, max_rows: u32| v1::LeaseTaskRequest {
        worker_id: worker,
        wait_us: 0,
        max_rows,
    };
    let resp = w.lease_task(lease(a, 4)).await.unwrap().into_inner();
    let run = leased(resp);
    assert!(!run.is_empty(), "a task");
    let rows: Vec<(u32, u32)> = run.iter().map(|t| (t.y0, t.y1)).collect();
    assert_eq!(rows, vec![(0, 1), (1, 2), (2, 3), (3, 4)]);
    let ids: Vec<u64> = run.iter().map(|t| t.lease_id).collect();
    let resp = w.lease_task(lease(b, 1)).await.unwrap().into_inner();
    let mut theirs = leased(resp);
    assert_eq!(theirs.len(), 1, "max_rows 1: a task for b, no run");
    let theirs = theirs.remove(0);
    let band = |y0: u32, y1: u32| pixels_to_wire(&renderer.render_rows(y0..y1).pixels);
    let forged_run = |leases: &[u64], pixels: Vec<f32>| v1::CompleteTaskRequest {
        lease_ids: leases.to_vec(),
        ..complete(a, leases[0], pixels)
    };
    for (leases, pixels, code) in [
        (vec![ids[0], ids[2]], band(0, 2), Code::InvalidArgument),
        (
            vec![ids[0], ids[1], ids[1]],
            band(0, 3),
            Code::InvalidArgument,
        ),
        (
            vec![ids[2], ids[3], theirs.lease_id],
            band(2, 5),
            Code::PermissionDenied,
        ),
        (ids.clone(), band(0, 3), Code::InvalidArgument),
        (vec![ids[0], 1 << 40], band(0, 2), Code::NotFound),
    ] {
        let e = w
            .complete_task(forged_run(&leases, pixels))
            .await
            .unwrap_err();
        assert_eq!(e.code(), code, "{leases:?}: {e:?}");
    }
    let now = client
        .get_job(v1::GetJobRequest { job_id: job })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(now.rows_done, 0, "no forged run counted a row");
    // The honest run, packed, also leasing the next run.
    let (_, packed) = encode_pixels(
        &renderer.render_rows(0..4).pixels,
        v1::PixelEncoding::Rgb8Lz4,
    );
    let r = w
        .complete_task(v1::CompleteTaskRequest {
            encoding: v1::PixelEncoding::Rgb8Lz4 as i32,
            packed,
            lease_next: true,
            lease_max_rows: 4,
            ..forged_run(&ids, vec![])
        })
        .await
        .unwrap()
        .into_inner();
    assert!(r.accepted, "{r:?}");
    assert_eq!(r.tasks_accepted, 4);
    let next: Vec<v1::Task> = r.next;
    assert!(!next.is_empty());
    for pair in next.windows(2) {
        assert_eq!(pair[0].y1, pair[1].y0, "the next run is consecutive");
    }
    // Finish honestly: b's row, the next run, then one task at a time.
    let mut pending: Vec<(u64, v1::Task)> = vec![(b, theirs)];
    pending.extend(next.into_iter().map(|t| (a, t)));
    while let Some((worker, t)) = pending.pop() {
        let r = w
            .complete_task(complete(worker, t.lease_id, band(t.y0, t.y1)))
            .await
            .unwrap()
            .into_inner();
        assert!(r.accepted, "{r:?}");
        if pending.is_empty() {
            let resp = w.lease_task(lease(a, 1)).await.unwrap().into_inner();
            pending.extend(leased(resp).into_iter().map(|t| (a, t)));
        }
    }
    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished, "{done:?}");
    assert!(fetch(&mut client, job).await == local_png(&path, &settings));
    master.stop().await;
}
