//! The OpenAPI 3.1 document of the HTTP API, derived (utoipa) from the
//! handlers' annotations in [`super::http`] and the types their bodies are:
//! the request is the proto messages' JSON form, the answer the planner's
//! JSON model. Served at `/openapi.json` and printed by `graspd openapi`.

use std::sync::OnceLock;

use utoipa::openapi::security::{Http, HttpAuthScheme, SecurityScheme};
use utoipa::OpenApi;

use super::http;

#[derive(OpenApi)]
#[openapi(
    info(
        title = "graspd",
        description = "Grasp planning for unknown objects from one depth view (Lei & Wisse, IROS 2014). \
                       The same service answers gRPC (`grasp.v1.GraspPlanner`) on this port."
    ),
    paths(http::plan, http::robots, http::healthz, http::ready, http::metrics, http::openapi_json),
    modifiers(&BearerScheme),
    tags(
        (name = "planning", description = "Plans for a robot's view."),
        (name = "operations", description = "Health, readiness, metrics, this document."),
    )
)]
struct ApiDoc;

/// Robot tokens (`[[robots]] token_sha256`) and the operator token, as
/// `authorization: Bearer ...`; optional where no credential is configured.
struct BearerScheme;

impl utoipa::Modify for BearerScheme {
    fn modify(&self, doc: &mut utoipa::openapi::OpenApi) {
        let components = doc.components.get_or_insert_with(Default::default);
        components.add_security_scheme(
            "bearer",
            SecurityScheme::Http(Http::new(HttpAuthScheme::Bearer)),
        );
    }
}

/// The document.
pub fn document() -> utoipa::openapi::OpenApi {
    ApiDoc::openapi()
}

/// The document as pretty JSON, built once. Optional headers are given
/// as plain strings and integers: utoipa marks an optional parameter
/// nullable, and a header cannot be null.
pub fn json() -> &'static str {
    static JSON: OnceLock<String> = OnceLock::new();
    JSON.get_or_init(|| {
        let mut doc = serde_json::to_value(document()).unwrap_or_default();
        let operations = doc["paths"]
            .as_object_mut()
            .into_iter()
            .flat_map(|p| p.values_mut());
        for op in
            operations.flat_map(|o| o.as_object_mut().into_iter().flat_map(|o| o.values_mut()))
        {
            let params = op.get_mut("parameters").and_then(|p| p.as_array_mut());
            for param in params.into_iter().flatten() {
                if let Some(types) = param["schema"]["type"].as_array() {
                    let kept: Vec<_> = types.iter().filter(|t| *t != "null").cloned().collect();
                    if let [one] = kept.as_slice() {
                        param["schema"]["type"] = one.clone();
                    }
                }
            }
        }
        serde_json::to_string_pretty(&doc)
            .unwrap_or_else(|e| format!("{{\"error\": \"openapi: {e}\"}}"))
    })
}
