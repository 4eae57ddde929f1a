//! The passes around the solve that keep a step valid: the untangle guard's
//! move check, the sliver repair, and the shape solve and relaxation around
//! the vertices the guard held back.

use super::*;

impl Offsetter {
    /// Relaxes again around the faces of `mesh` (the step's result) below
    /// `params.repair.sliver_angle`, then, with `guard`, guards that change as the
    /// step was guarded (without, the step's guard comes after and the
    /// report's guard part is empty). Skipped when relaxation is off, the
    /// step was given back whole (the mesh is the step start, repaired
    /// before), or there is no sliver.
    pub(super) fn repair_slivers(
        &mut self,
        mesh: &mut TriMesh,
        given_back: bool,
        guard: bool,
    ) -> Result<Option<(SliverReport, UntangleReport)>, OffsetError> {
        if !self.params.relax.enabled || self.params.repair.sliver_angle <= 0.0 || given_back {
            return Ok(None);
        }
        let options = SliverRepairOptions {
            min_angle_deg: self.params.repair.sliver_angle,
            ..SliverRepairOptions::default()
        };
        let before = mesh.positions.clone();
        let repair = repair_slivers(
            mesh,
            &self.topo,
            &self.roles,
            self.allowed.reference(),
            &options,
        );
        if repair.moved_vertices == 0 {
            return Ok(None);
        }
        // The repair moves vertices within their faces' planes, off a curved
        // primitive. With the surfaces' miter the primitives are the shape to
        // keep, so they go back (00007974_5's holes of radius 0.5 at sigma
        // 0.002: vertices next to the rims were up to 0.15 off the offset
        // cylinder). With the facets' miter the repair stands: going back
        // undid part of it next to the nut's creases at -2% (kept-crease
        // mean 1.47 degrees instead of 1.11).
        if self.params.start.surface_miter {
            self.miter.onto_primitives(&before, &mut mesh.positions);
        }
        let guard = if self.params.guard.untangle && guard {
            self.guard_move(&before, mesh)?
        } else {
            UntangleReport::default()
        };
        Ok(Some((repair, guard)))
    }

    /// Guards a move of `mesh` from `before` (the step's result) made after
    /// the step's guard: undone where it crosses or turns faces over, never
    /// held wider, since the vertices it moved were the step's already.
    pub(super) fn guard_move(
        &mut self,
        before: &[DVec3],
        mesh: &mut TriMesh,
    ) -> Result<UntangleReport, OffsetError> {
        let options = UntangleOptions {
            max_widened_rings: 0,
            ..UntangleOptions::default()
        };
        let (report, pairs) = untangle(before, mesh, &self.topo, &self.allowed, &options)?;
        self.allowed.advance(&pairs, mesh)?;
        Ok(report)
    }

    /// Places the vertices the untangle guard has ever held, and their
    /// [`HELD_SHAPE_RINGS`] ring, by the hinge energy with shape rows
    /// (`offset/held_shape.rs`; the user's fixed parts stay), then guards
    /// that move as the step was guarded. Skipped when relaxation, the
    /// guard or the sharp term is off, the step was given back whole, or
    /// nothing was ever held.
    pub(super) fn solve_held_shape(
        &mut self,
        mesh: &mut TriMesh,
        given_back: bool,
    ) -> Result<Option<(HeldShapeReport, UntangleReport)>, OffsetError> {
        let iterations = self.params.repair.held_shape_iterations;
        if iterations == 0
            || !self.params.relax.enabled
            || !self.params.guard.untangle
            || !self.params.solve.sharp
            || given_back
            || !self.ever_held.iter().any(|&h| h)
        {
            return Ok(None);
        }
        let mut region = self.ever_held.clone();
        self.topo.grow_rings(&mut region, HELD_SHAPE_RINGS);
        // The user's fixed parts stay where the step's solve pins them.
        if let Some(g) = &self.groups {
            for (r, &fixed) in region.iter_mut().zip(&g.fixed_vertex) {
                *r &= !fixed;
            }
        }
        let before = mesh.positions.clone();
        let options = HeldShapeOptions {
            iterations,
            ..HeldShapeOptions::default()
        };
        let report = solve_held_shape(
            mesh,
            &self.topo,
            &self.history[0],
            &self.hinges,
            self.params.solve.sharp_residual,
            &region,
            &options,
        )?;
        let guard = self.guard_move(&before, mesh)?;
        Ok(Some((report, guard)))
    }

    /// [`RepairOptions::held_relax_passes`](crate::offset::RepairOptions::held_relax_passes) more passes of the relaxation over
    /// the vertices the untangle guard has ever held and their
    /// [`HELD_RELAX_RINGS`] rings, projected like the step's own.
    pub(super) fn relax_around_held(&self, mesh: &mut TriMesh) {
        let passes = self.params.repair.held_relax_passes;
        if passes == 0 || !self.ever_held.iter().any(|&h| h) {
            return;
        }
        let mut region = self.ever_held.clone();
        self.topo.grow_rings(&mut region, HELD_RELAX_RINGS);
        relax_region_and_project(
            mesh,
            &self.topo,
            &self.roles,
            Some(&region),
            passes,
            LineSpacing::Input,
        );
    }
}
