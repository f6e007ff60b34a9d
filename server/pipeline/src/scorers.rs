//! The grasp-quality scorers a pipeline can rank with, by name, and which one a call gets: the
//! one the request names, else the default.

use std::collections::BTreeMap;
use std::sync::Arc;

use graspd_grasp::Scorer;

use crate::error::PlanningError;

/// A scorer with the name it is loaded under.
pub type NamedScorer = (String, Arc<dyn Scorer>);

/// Named scorers and the default among them.
#[derive(Clone, Default)]
pub struct Scorers {
    by_name: BTreeMap<String, Arc<dyn Scorer>>,
    default: Option<String>,
}

impl std::fmt::Debug for Scorers {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Scorers")
            .field("names", &self.names())
            .field("default", &self.default)
            .finish()
    }
}

impl Scorers {
    /// No scorer: learned ranking is refused, AUTO means analytic.
    #[must_use]
    pub fn none() -> Self {
        Self::default()
    }

    /// These scorers, `default` the one a request that names none gets (`None`, or a name not
    /// among them: the first by name).
    #[must_use]
    pub fn new(by_name: BTreeMap<String, Arc<dyn Scorer>>, default: Option<&str>) -> Self {
        let default = default
            .filter(|name| by_name.contains_key(*name))
            .map(str::to_owned)
            .or_else(|| by_name.keys().next().cloned());
        Self { by_name, default }
    }

    /// Their names, sorted.
    #[must_use]
    pub fn names(&self) -> Vec<&str> {
        self.by_name.keys().map(String::as_str).collect()
    }

    /// The default's name.
    #[must_use]
    pub fn default_name(&self) -> Option<&str> {
        self.default.as_deref()
    }

    /// The scorer a call asking for `name` gets (`None` or empty: the default), with its name;
    /// `Ok(None)` when there is none at all.
    ///
    /// # Errors
    /// [`PlanningError::UnknownModel`] for a name that is not loaded.
    pub fn pick(&self, name: Option<&str>) -> Result<Option<NamedScorer>, PlanningError> {
        let name = match name.filter(|n| !n.is_empty()) {
            Some(name) => name,
            None => match &self.default {
                Some(name) => name.as_str(),
                None => return Ok(None),
            },
        };
        match self.by_name.get(name) {
            Some(scorer) => Ok(Some((name.to_owned(), Arc::clone(scorer)))),
            None => Err(PlanningError::UnknownModel {
                name: name.to_owned(),
                loaded: self.names().iter().map(|n| (*n).to_owned()).collect(),
            }),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Constant(f32);
    impl Scorer for Constant {
        fn score(&self, _: &[f32], rows: usize) -> Result<Vec<f32>, String> {
            Ok(vec![self.0; rows])
        }
    }

    fn two() -> Scorers {
        let mut by_name: BTreeMap<String, Arc<dyn Scorer>> = BTreeMap::new();
        by_name.insert("b".into(), Arc::new(Constant(0.2)));
        by_name.insert("a".into(), Arc::new(Constant(0.1)));
        Scorers::new(by_name, Some("b"))
    }

    #[test]
    fn a_request_gets_the_named_scorer_or_the_default() {
        let scorers = two();
        assert_eq!(scorers.names(), ["a", "b"]);
        let score = |name: Option<&str>| {
            let (picked, scorer) = scorers.pick(name).unwrap().unwrap();
            (picked, scorer.score(&[], 1).unwrap()[0])
        };
        assert_eq!(score(None), ("b".to_owned(), 0.2));
        assert_eq!(score(Some("")), ("b".to_owned(), 0.2));
        assert_eq!(score(Some("a")), ("a".to_owned(), 0.1));
        assert!(Scorers::none().pick(None).unwrap().is_none());
    }

    #[test]
    fn an_unknown_name_is_refused_naming_the_loaded_ones() {
        let err = two().pick(Some("c")).err().unwrap();
        assert_eq!(
            err.to_string(),
            "grasp_model: no grasp-quality model `c` is loaded; loaded: [a, b]"
        );
        let err = Scorers::none().pick(Some("c")).err().unwrap();
        assert!(err.to_string().ends_with("loaded: []"), "{err}");
    }

    #[test]
    fn a_default_not_among_them_falls_back_to_the_first() {
        let mut by_name: BTreeMap<String, Arc<dyn Scorer>> = BTreeMap::new();
        by_name.insert("z".into(), Arc::new(Constant(0.0)));
        assert_eq!(Scorers::new(by_name, Some("x")).default_name(), Some("z"));
    }
}
