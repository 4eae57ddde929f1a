//! Undo and redo of the editor's edits: the patch ids (brush strokes,
//! auto-segmentation), the patches marked for quadric regularization and
//! the offset parameters, kept as whole snapshots.
//!
//! Why snapshots and not commands: an edit's result may come from the
//! worker later (auto-segmentation), and a snapshot of the state before it
//! undoes any edit the same way, whoever made it. One snapshot of a 30k-face
//! part is 120 KB; [`UNDO_DEPTH`] of them stay.

use super::state::ParamsUi;
use std::collections::BTreeSet;
use std::sync::Arc;

/// Edits kept for undo.
pub const UNDO_DEPTH: usize = 100;

/// What an undo step restores.
#[derive(Clone, Debug, PartialEq)]
pub struct EditState {
    /// Patch id of every input face (`None`: the file had none and nothing was painted).
    pub patches: Option<Arc<Vec<u32>>>,
    /// Patches held on a fitted quadric.
    pub quadric_patches: BTreeSet<u32>,
    /// The offset parameters.
    pub params: ParamsUi,
}

/// The undo and redo stacks over [`EditState`]s.
#[derive(Debug, Default)]
pub struct UndoHistory {
    undo: Vec<EditState>,
    redo: Vec<EditState>,
    /// The state as of the last observation.
    last: Option<EditState>,
}

impl UndoHistory {
    /// Notes the state between edits (the editor calls it once a frame while
    /// no stroke, drag or segmentation is in progress): a state that differs
    /// from the last one observed makes that one an undo step, and clears
    /// the redo stack.
    pub fn observe(&mut self, now: &EditState) {
        match &self.last {
            Some(last) if last == now => {}
            Some(_) => {
                if let Some(last) = self.last.replace(now.clone()) {
                    self.undo.push(last);
                    if self.undo.len() > UNDO_DEPTH {
                        self.undo.remove(0);
                    }
                }
                self.redo.clear();
            }
            None => self.last = Some(now.clone()),
        }
    }

    /// The state to go back to from `now`, if any (`now` becomes a redo step).
    pub fn undo(&mut self, now: EditState) -> Option<EditState> {
        let back = self.undo.pop()?;
        self.redo.push(now);
        self.last = Some(back.clone());
        Some(back)
    }

    /// The state to go forward to from `now`, if any (`now` becomes an undo step).
    pub fn redo(&mut self, now: EditState) -> Option<EditState> {
        let forward = self.redo.pop()?;
        self.undo.push(now);
        self.last = Some(forward.clone());
        Some(forward)
    }

    /// Whether there is something to undo.
    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    /// Whether there is something to redo.
    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Forgets everything (a new mesh: old patch ids mean nothing on it).
    pub fn clear(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(patch: u32, sigma: f64) -> EditState {
        EditState {
            patches: Some(Arc::new(vec![patch; 3])),
            quadric_patches: BTreeSet::new(),
            params: ParamsUi {
                sigma,
                ..ParamsUi::default()
            },
        }
    }

    #[test]
    fn undo_and_redo_walk_the_observed_states() {
        let mut h = UndoHistory::default();
        let (a, b, c) = (state(0, 0.005), state(1, 0.005), state(1, 0.01));
        h.observe(&a);
        h.observe(&a);
        assert!(!h.can_undo(), "an unchanged state is no edit");
        h.observe(&b);
        h.observe(&c);
        assert_eq!(h.undo(c.clone()), Some(b.clone()));
        assert_eq!(h.undo(b.clone()), Some(a.clone()));
        assert_eq!(h.undo(a.clone()), None);
        // Observing the restored state is no new edit.
        h.observe(&a);
        assert_eq!(h.redo(a.clone()), Some(b.clone()));
        h.observe(&b);
        assert_eq!(h.redo(b.clone()), Some(c.clone()));
        assert!(!h.can_redo());
        // A new edit after an undo drops the redo branch.
        assert_eq!(h.undo(c.clone()), Some(b.clone()));
        let d = state(2, 0.005);
        h.observe(&d);
        assert!(!h.can_redo());
        assert_eq!(h.undo(d), Some(b));
    }

    #[test]
    fn the_stack_keeps_the_newest_edits() {
        let mut h = UndoHistory::default();
        for k in 0..(UNDO_DEPTH as u32 + 10) {
            h.observe(&state(k, 0.005));
        }
        let mut back = 0;
        let mut now = state(UNDO_DEPTH as u32 + 9, 0.005);
        while let Some(s) = h.undo(now.clone()) {
            now = s;
            back += 1;
        }
        assert_eq!(back, UNDO_DEPTH);
        assert_eq!(now, state(9, 0.005));
    }
}
