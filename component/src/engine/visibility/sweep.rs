//! The production viewshed (placeholder until the visibility work lands: delegates to R3 so the
//! rest of the engine can be built against the [`Viewshed`] interface).

use super::{ReferenceR3, Viewshed, ViewshedRequest, VisibilityError};
use crate::engine::grid::Grid;

/// Production viewshed.
#[derive(Debug, Default, Clone)]
pub struct SweepViewshed {
    inner: ReferenceR3,
}

impl SweepViewshed {
    /// A viewshed with empty scratch.
    pub fn new() -> Self {
        Self::default()
    }
}

impl Viewshed for SweepViewshed {
    fn name(&self) -> &'static str {
        "sweep"
    }

    fn compute(&mut self, terrain: &Grid<f32>, req: &ViewshedRequest, out: &mut [u8]) -> Result<(), VisibilityError> {
        self.inner.compute(terrain, req, out)
    }
}
