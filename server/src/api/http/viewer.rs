//! The viewer: a page at `/` that lists the sessions and shows the chosen one's map in
//! 3-D, live from the push channel (`viewer/viewer.js`). Its files are compiled into the
//! binary and nothing is fetched from elsewhere at run time; three.js r170 is vendored
//! under `viewer/vendor/three/` with its MIT licence. The page holds no data itself, so
//! it needs no token; what it asks of the API does (a token in its settings).

use axum::extract::Path;
use axum::http::{Uri, header};
use axum::response::{IntoResponse, Response};

use crate::api::http::error::no_route;

/// The page.
const INDEX: &str = include_str!("viewer/index.html");

/// `/viewer/<name>`: its content type and text.
const ASSETS: &[(&str, &str, &str)] = &[
    ("viewer.js", "text/javascript", include_str!("viewer/viewer.js")),
    (
        "three.module.min.js",
        "text/javascript",
        include_str!("viewer/vendor/three/three.module.min.js"),
    ),
    (
        "OrbitControls.js",
        "text/javascript",
        include_str!("viewer/vendor/three/OrbitControls.js"),
    ),
    (
        "three-LICENSE",
        "text/plain",
        include_str!("viewer/vendor/three/LICENSE"),
    ),
];

pub(super) async fn index() -> Response {
    ([(header::CONTENT_TYPE, "text/html; charset=utf-8")], INDEX).into_response()
}

pub(super) async fn asset(Path(name): Path<String>, uri: Uri) -> Response {
    match ASSETS.iter().find(|(file, _, _)| *file == name) {
        Some((_, content_type, text)) => ([(header::CONTENT_TYPE, *content_type)], *text).into_response(),
        None => no_route(uri).await.into_response(),
    }
}
