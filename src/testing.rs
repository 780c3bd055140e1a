//! Checks and fixtures the crate's unit tests share.

/// Asserts that `docs` names exactly the fields `value` serialises, in their order: a
/// field added without its doc (or a doc left for a removed field) fails.
pub fn assert_docs_name_every_field<T: serde::Serialize>(value: &T, docs: &[(&str, &str)]) {
    let json = serde_json::to_value(value).expect("serialises");
    let fields: Vec<&str> = json
        .as_object()
        .expect("a struct")
        .keys()
        .map(String::as_str)
        .collect();
    let documented: Vec<&str> = docs.iter().map(|(name, _)| *name).collect();
    assert_eq!(documented, fields);
}

/// `#[test] fn field_docs_name_exactly_the_fields_in_order`: `$docs` names exactly the
/// fields of `$type::default()`, in order.
macro_rules! field_docs_test {
    ($type:ty, $docs:expr) => {
        #[test]
        fn field_docs_name_exactly_the_fields_in_order() {
            $crate::testing::assert_docs_name_every_field(&<$type>::default(), &$docs);
        }
    };
}
pub(crate) use field_docs_test;

/// An env config whose observation has every block: three preview entries, the error
/// integral, moving averages of 0.1 s and 1 s, the rig's entries (the builder's and the
/// fitted ones), the response entries and the slack entries.
pub fn config_with_every_block() -> crate::task::env::EnvConfig {
    crate::task::env::EnvConfig {
        preview_steps: 3,
        error_integral_seconds: 2.0,
        average_seconds: vec![0.1, 1.0],
        observe_rig: true,
        observe_fitted_rig: true,
        observe_response: true,
        observe_slack: true,
        ..Default::default()
    }
}
