//! The master's web face: a live dashboard and `/metrics`, served by axum on the same
//! tokio runtime as the gRPC server, from a second listener (`octofarm serve --http ADDR`).
//!
//! Owns: the HTTP routes, their token check, the dashboard assets (compiled into the
//! binary from `master/assets/dashboard/`: plain HTML, CSS and one script, no build step,
//! nothing from a CDN), the JSON shapes the pages read ([`views`]), the server-sent event
//! streams ([`sse`]) and serving the Prometheus text ([`crate::metrics`]). Must not touch: scheduling
//! (it reads snapshots and cancels through `Farm::cancel`, as gRPC CancelJob does, so a cancel is stored) or the gRPC services.
//!
//! | route | what |
//! |---|---|
//! | `GET /` | the job list (submit time, state, duration, link to the PNG) |
//! | `GET /farm` | every worker: name, threads, state, current task, rows, busy share, last seen |
//! | `GET /jobs/{id}` | one job: the image filling in, rows done, rate, ETA, cancel button |
//! | `GET /jobs/{id}/image.png` | the finished image (409 before it is finished) |
//! | `POST /jobs/{id}/cancel` | cancel; answers 303 to the job page (a plain form works) |
//! | `GET /api/jobs`, `/api/farm`, `/api/jobs/{id}` | the same data as JSON |
//! | `GET /events/jobs`, `/events/farm`, `/events/jobs/{id}` | the same as server-sent events |
//! | `GET /metrics` | Prometheus text exposition |
//! | `GET /assets/{file}` | the stylesheet and script |
//!
//! When a token is configured (the dashboard's own, else the clients' credential) every
//! route wants it, as `Authorization: Bearer <token>` (the scheme in any case),
//! `?token=<token>` or the cookie that sets: a `GET` with `?token=` is answered with a
//! `SameSite=Strict` cookie, so the page's own requests and event streams carry it, and a
//! 303 redirect to the same URL without the token, which leaves the address bar and history.

pub mod sse;
pub mod views;

use crate::config::HttpListen;
use crate::error::FarmError;
use crate::farm::Farm;
use crate::metrics;
use axum::Router;
use axum::extract::{Path, Request, State};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, header};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Redirect, Response};
use axum::routing::{get, post};
use std::sync::Arc;
use tokio::task::JoinHandle;

/// Name of the cookie that carries the token after a `?token=` visit.
pub const TOKEN_COOKIE: &str = "octofarm_token";

/// State shared by the handlers.
#[derive(Clone)]
struct App {
    farm: Arc<Farm>,
    token: Option<Arc<str>>,
}

/// Bind (or take) the listener and serve until the farm shuts down; `None` when the config
/// asks for no HTTP server.
pub(crate) async fn start(farm: Arc<Farm>) -> Result<Option<JoinHandle<()>>, FarmError> {
    let Some(cfg) = farm.config.http.clone() else {
        return Ok(None);
    };
    let io = |what: String| {
        move |source| FarmError::Io {
            path: what.into(),
            source,
        }
    };
    let listener = match &cfg.listen {
        HttpListen::Addr(addr) => tokio::net::TcpListener::bind(addr)
            .await
            .map_err(io(addr.to_string()))?,
        HttpListen::Bound(l) => {
            let std = l.try_clone().map_err(io("http listener".into()))?;
            std.set_nonblocking(true)
                .map_err(io("http listener".into()))?;
            tokio::net::TcpListener::from_std(std).map_err(io("http listener".into()))?
        }
    };
    let app = App {
        farm: farm.clone(),
        // A dashboard token of its own, else the clients' (it cancels jobs, as clients do).
        token: cfg
            .token
            .or_else(|| farm.config.client_credential().map(str::to_string))
            .map(Into::into),
    };
    match listener.local_addr() {
        Ok(at) => tracing::info!("dashboard on http://{at}/ (metrics at /metrics)"),
        Err(e) => tracing::warn!("dashboard listener: {e}"),
    }
    let router = router(app);
    let mut stop = farm.shutdown.clone();
    Ok(Some(tokio::spawn(async move {
        let _ = axum::serve(listener, router)
            .with_graceful_shutdown(async move {
                let _ = stop.wait_for(|s| *s).await;
            })
            .await;
    })))
}

fn router(app: App) -> Router {
    Router::new()
        .route("/", get(page_jobs))
        .route("/farm", get(page_farm))
        .route("/jobs/{id}", get(page_job))
        .route("/jobs/{id}/image.png", get(image))
        .route("/jobs/{id}/cancel", post(cancel))
        .route("/api/jobs", get(api_jobs))
        .route("/api/farm", get(api_farm))
        .route("/api/jobs/{id}", get(api_job))
        .route("/events/jobs", get(sse::jobs))
        .route("/events/farm", get(sse::farm))
        .route("/events/jobs/{id}", get(sse::job))
        .route("/metrics", get(metrics_text))
        .route("/assets/style.css", get(style))
        .route("/assets/app.js", get(script))
        .layer(axum::middleware::from_fn_with_state(app.clone(), auth))
        .with_state(app)
}

/// Equal without an early exit on the first differing byte.
fn same(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

/// The token a request offers: bearer header, `?token=`, or the cookie; and whether it came
/// in the query (then the answer sets the cookie).
fn offered(headers: &HeaderMap, query: Option<&str>) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    for v in headers.get_all(header::AUTHORIZATION) {
        if let Some(t) = crate::auth::bearer_token(v.as_bytes()) {
            out.push((String::from_utf8_lossy(t).trim().to_string(), false));
        }
    }
    for pair in query.unwrap_or("").split('&') {
        if let Some(t) = pair.strip_prefix("token=") {
            out.push((percent_decode(t), true));
        }
    }
    for v in headers.get_all(header::COOKIE) {
        for c in v.to_str().unwrap_or("").split(';') {
            if let Some(t) = c
                .trim()
                .strip_prefix(TOKEN_COOKIE)
                .and_then(|c| c.strip_prefix('='))
            {
                out.push((percent_decode(t), false));
            }
        }
    }
    out
}

/// `%XX` and `+` decoding for a query value.
fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < b.len() => {
                match s
                    .get(i + 1..i + 3)
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                {
                    Some(v) => {
                        out.push(v);
                        i += 2;
                    }
                    None => out.push(b'%'),
                }
            }
            c => out.push(c),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

async fn auth(State(app): State<App>, req: Request, next: Next) -> Response {
    let Some(token) = app.token.clone() else {
        return next.run(req).await;
    };
    let offers = offered(req.headers(), req.uri().query());
    let Some((_, via_query)) = offers
        .iter()
        .find(|(t, _)| same(t.as_bytes(), token.as_bytes()))
    else {
        return (
            StatusCode::UNAUTHORIZED,
            [(header::WWW_AUTHENTICATE, "Bearer realm=\"octofarm\"")],
            "this master wants a token: Authorization: Bearer <token>, or ?token=<token>\n",
        )
            .into_response();
    };
    let via_query = *via_query;
    // A page opened with ?token= is answered with the cookie and a redirect to the same URL
    // without the token, so the secret leaves the address bar and the history.
    let clean = (via_query && matches!(*req.method(), Method::GET | Method::HEAD))
        .then(|| without_token(req.uri().path(), req.uri().query()));
    let mut res = match clean {
        Some(to) => Redirect::to(&to).into_response(),
        None => next.run(req).await,
    };
    if via_query {
        let cookie = format!(
            "{TOKEN_COOKIE}={}; Path=/; HttpOnly; SameSite=Strict",
            token
                .bytes()
                .map(|c| if c.is_ascii_alphanumeric() || b"-._~".contains(&c) {
                    (c as char).to_string()
                } else {
                    format!("%{c:02X}")
                })
                .collect::<String>()
        );
        if let Ok(v) = HeaderValue::from_str(&cookie) {
            res.headers_mut().append(header::SET_COOKIE, v);
        }
    }
    res
}

/// `path?query` without its `token=` pairs (and without `?` when nothing is left).
fn without_token(path: &str, query: Option<&str>) -> String {
    let kept: Vec<&str> = query
        .unwrap_or("")
        .split('&')
        .filter(|p| !p.is_empty() && !p.starts_with("token="))
        .collect();
    if kept.is_empty() {
        path.to_string()
    } else {
        format!("{path}?{}", kept.join("&"))
    }
}

/// A farm error as an HTTP answer.
fn error(e: FarmError) -> Response {
    let code = match &e {
        FarmError::UnknownJob(_) => StatusCode::NOT_FOUND,
        FarmError::NotFinished { .. } => StatusCode::CONFLICT,
        _ => StatusCode::INTERNAL_SERVER_ERROR,
    };
    (code, format!("{e}\n")).into_response()
}

const LAYOUT: &str = include_str!("../../assets/dashboard/layout.html");
const STYLE: &str = include_str!("../../assets/dashboard/style.css");
const SCRIPT: &str = include_str!("../../assets/dashboard/app.js");

/// A page: the layout with its title and main content filled in.
fn page(title: &str, body_attrs: &str, main: &str) -> Html<String> {
    Html(
        LAYOUT
            .replace("{{title}}", title)
            .replace("{{body}}", body_attrs)
            .replace("{{main}}", main),
    )
}

async fn page_jobs() -> Html<String> {
    page(
        "Jobs",
        r#"data-page="jobs""#,
        include_str!("../../assets/dashboard/jobs.html"),
    )
}

async fn page_farm() -> Html<String> {
    page(
        "Farm",
        r#"data-page="farm""#,
        include_str!("../../assets/dashboard/farm.html"),
    )
}

async fn page_job(State(app): State<App>, Path(id): Path<u64>) -> Response {
    if let Err(e) = app.farm.sched().job(id) {
        return error(e);
    }
    page(
        &format!("Job {id}"),
        &format!(r#"data-page="job" data-job="{id}""#),
        &include_str!("../../assets/dashboard/job.html").replace("{{id}}", &id.to_string()),
    )
    .into_response()
}

async fn image(State(app): State<App>, Path(id): Path<u64>) -> Response {
    match app.farm.sched().image(id) {
        Ok(png) => (
            [
                (header::CONTENT_TYPE, HeaderValue::from_static("image/png")),
                (
                    header::CONTENT_DISPOSITION,
                    HeaderValue::from_str(&format!("inline; filename=\"job-{id}.png\""))
                        .unwrap_or(HeaderValue::from_static("inline")),
                ),
            ],
            png.as_ref().clone(),
        )
            .into_response(),
        Err(e) => error(e),
    }
}

async fn cancel(State(app): State<App>, Path(id): Path<u64>) -> Response {
    match app.farm.cancel(id).await {
        Ok(_) => Redirect::to(&format!("/jobs/{id}")).into_response(),
        Err(e) => error(e),
    }
}

fn json(v: serde_json::Value) -> Response {
    ([(header::CONTENT_TYPE, "application/json")], v.to_string()).into_response()
}

async fn api_jobs(State(app): State<App>) -> Response {
    let jobs = app.farm.sched().jobs();
    json(views::jobs(&jobs))
}

async fn api_farm(State(app): State<App>) -> Response {
    let (workers, lost, timeout) = {
        let s = app.farm.sched();
        (
            s.workers(),
            s.lost_registrations(),
            s.config().lease_timeout,
        )
    };
    json(views::farm(&workers, &lost, timeout))
}

async fn api_job(State(app): State<App>, Path(id): Path<u64>) -> Response {
    match app.farm.sched().job(id) {
        Ok(j) => json(views::job(&j)),
        Err(e) => error(e),
    }
}

async fn metrics_text(State(app): State<App>) -> Response {
    let (jobs, workers) = {
        let s = app.farm.sched();
        (s.jobs(), s.workers())
    };
    (
        [(
            header::CONTENT_TYPE,
            "text/plain; version=0.0.4; charset=utf-8",
        )],
        metrics::render(&jobs, &workers, &app.farm.rpc),
    )
        .into_response()
}

async fn style() -> Response {
    ([(header::CONTENT_TYPE, "text/css; charset=utf-8")], STYLE).into_response()
}

async fn script() -> Response {
    (
        [(header::CONTENT_TYPE, "text/javascript; charset=utf-8")],
        SCRIPT,
    )
        .into_response()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_are_found_in_header_query_and_cookie() {
        let mut h = HeaderMap::new();
        h.insert(
            header::AUTHORIZATION,
            HeaderValue::from_static("Bearer abc"),
        );
        h.insert(
            header::COOKIE,
            HeaderValue::from_static("x=1; octofarm_token=c%20d"),
        );
        let got = offered(&h, Some("a=1&token=q%2Bx+y"));
        assert_eq!(
            got,
            vec![
                ("abc".to_string(), false),
                ("q+x y".to_string(), true),
                ("c d".to_string(), false)
            ]
        );
        assert!(same(b"abc", b"abc"));
        assert!(!same(b"abc", b"abd"));
        assert!(!same(b"abc", b"ab"));
        assert_eq!(percent_decode("100%"), "100%");
        h.insert(
            header::AUTHORIZATION,
            HeaderValue::from_static("bearer low"),
        );
        assert_eq!(offered(&h, None)[0], ("low".to_string(), false));
    }

    #[test]
    fn the_redirect_after_a_token_visit_keeps_everything_but_the_token() {
        assert_eq!(without_token("/", Some("token=abc")), "/");
        assert_eq!(
            without_token("/jobs/3", Some("a=1&token=x&b=2")),
            "/jobs/3?a=1&b=2"
        );
        assert_eq!(without_token("/farm", None), "/farm");
    }
}
