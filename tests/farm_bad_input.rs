//! Bad input is refused and leaves the farm unaffected: an invalid scene at submit, and
//! results of the wrong length, for an unknown task, or on another worker's lease.

mod common;
use common::*;
use octofarm_proto::convert::{counters_to_wire, pixels_to_wire};
use octofarm_proto::v1;
use octofarm_shared::{Renderer, nff};
use std::time::Duration;
use tonic::Code;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_invalid_scene_is_refused_with_the_parser_message_and_nothing_is_queued() {
    // Proves: SubmitJob parses first; a bad scene is INVALID_ARGUMENT carrying the parser's
    // file:line:col message, and ListJobs stays empty.
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let err = client
        .submit_job(v1::SubmitJobRequest {
            scene: b"v\nfrom 0 0 1\nat 0 0 0\nup 0 1 0\nangle 45\nhither 1\nresolution 8 8\ns 0 0 0 oops\n".to_vec(),
            scene_name: "bad.nff".into(),
            settings: None,
            rows_per_task: 0,
            ..Default::default()
        })
        .await
        .expect_err("bad scene refused");
    assert_eq!(err.code(), Code::InvalidArgument);
    assert!(
        err.message().starts_with("bad.nff:8:"),
        "parser message: {}",
        err.message()
    );
    let empty = client
        .submit_job(v1::SubmitJobRequest::default())
        .await
        .expect_err("empty scene refused");
    assert_eq!(empty.code(), Code::InvalidArgument);
    let list = client
        .list_jobs(v1::ListJobsRequest::default())
        .await
        .unwrap()
        .into_inner();
    assert!(list.jobs.is_empty(), "nothing queued: {:?}", list.jobs);
    master.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_results_are_refused_and_the_image_is_unaffected() {
    // Proves: CompleteTask refuses a wrong pixel count (INVALID_ARGUMENT), an unknown lease
    // (NOT_FOUND) and another worker's lease (PERMISSION_DENIED); a duplicate is dropped;
    // the finished image is still exactly the local render.
    let path = scene("spd/balls-2.nff");
    let settings = sized(32, 8);
    let master = Master::start(test_config(Duration::from_secs(10))).await;
    let mut client = master.client().await;
    let job = submit(&mut client, &path, &settings).await;

    let mut w = master.worker_client().await;
    let a = register(&mut w, "a").await;
    let b = register(&mut w, "b").await;
    let renderer = Renderer::new(nff::load(&path).unwrap(), &settings).unwrap();
    let complete = complete_request;

    let mut first_lease = None;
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
        let block = renderer.render_rows(task.y0..task.y1);
        let good = pixels_to_wire(&block.pixels);
        if first_lease.is_none() {
            first_lease = Some(task.lease_id);
            let mut garbage = vec![1e6_f32; good.len() - 3];
            let e = w
                .complete_task(complete(a, task.lease_id, garbage.clone()))
                .await
                .unwrap_err();
            assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
            garbage.extend([1e6; 6]);
            let e = w
                .complete_task(complete(a, task.lease_id, garbage))
                .await
                .unwrap_err();
            assert_eq!(e.code(), Code::InvalidArgument, "{e:?}");
            let e = w
                .complete_task(complete(a, 987_654, good.clone()))
                .await
                .unwrap_err();
            assert_eq!(e.code(), Code::NotFound, "{e:?}");
            let e = w
                .complete_task(complete(b, task.lease_id, vec![1e6; good.len()]))
                .await
                .unwrap_err();
            assert_eq!(e.code(), Code::PermissionDenied, "{e:?}");
            let e = w
                .complete_task(complete(999, task.lease_id, good.clone()))
                .await
                .unwrap_err();
            assert_eq!(e.code(), Code::NotFound, "{e:?}");
            let j = client
                .get_job(v1::GetJobRequest { job_id: job })
                .await
                .unwrap()
                .into_inner();
            assert_eq!(j.rows_done, 0, "refused results counted no rows");
        }
        let mut req = complete(a, task.lease_id, good);
        req.counters = counters_to_wire(&block.counters);
        let ok = w.complete_task(req).await.unwrap().into_inner();
        assert!(ok.accepted, "{ok:?}");
    }
    let dup = w
        .complete_task(complete(a, first_lease.unwrap(), vec![1e6; 32 * 3]))
        .await
        .unwrap()
        .into_inner();
    assert!(!dup.accepted, "a duplicate result is dropped");

    let done = wait_final(&mut client, job).await;
    assert_eq!(done.state(), v1::JobState::Finished);
    assert_eq!(done.summary.unwrap().late_results, 1);
    assert!(
        fetch(&mut client, job).await == local_png(&path, &settings),
        "image unaffected"
    );
    master.stop().await;
}
