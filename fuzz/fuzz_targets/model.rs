//! The model the property targets are checked against: the golden MLP (8 observations, 2 actions).

use std::sync::OnceLock;

use gpo_export::model::Model;

pub fn golden_mlp() -> &'static Model {
    static M: OnceLock<Model> = OnceLock::new();
    M.get_or_init(|| {
        let text = include_str!("../../fixtures/golden/mlp/model.json");
        Model::from_bytes(text.as_bytes(), std::path::Path::new("model.json"))
            .expect("the fuzz model is valid")
    })
}
