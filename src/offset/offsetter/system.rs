//! The least-squares system of one step: samples and targets of the field
//! rows, the hinges, the quadric patches, the Jacobian pattern and the
//! mitered start.

use super::*;

impl Offsetter {
    /// Smooth (non-feature) hinges take their rest angle from the step-start
    /// mesh (ours). Relaxation slides vertices along curved surfaces, which
    /// changes the dihedral angles of smooth edges legitimately; holding them at
    /// the input's values made every step after the first start at a sharp
    /// energy hundreds of times the field's and spend its LM iterations
    /// undoing the relaxation. Feature edges keep the input's angles.
    pub(super) fn follow_smooth_hinges(&mut self, mesh_k: &TriMesh) {
        let kind = self.params.sharp_residual;
        for (h, &feature) in self.hinges.iter_mut().zip(&self.feature_hinge) {
            if !feature {
                h.rest = sharp::value(h, &mesh_k.positions, kind);
            }
        }
    }

    /// Builds planned step `step`'s problem (from 1) on `mesh_k` (normalised
    /// units) for `o_hat`.
    pub(super) fn build_system(
        &self,
        step: usize,
        mesh_k: &TriMesh,
        o_hat: f64,
    ) -> Result<StepSystem<'_>, OffsetError> {
        let sigma = self.params.sigma;
        let field_k = SmoothedWindingNumber::new(mesh_k, sigma, FieldOptions::offsetting())?;
        let mean_area = mesh_k.total_area() / mesh_k.num_faces() as f64;
        let sharp_weight = if self.params.sharp {
            (1e5 * mean_area * self.params.sharp_weight).sqrt()
        } else {
            0.0
        };
        let hinges = if self.params.sharp {
            self.hinges.as_slice()
        } else {
            &[]
        };
        let quadric = (!self.quadric_patches.is_empty()).then(|| {
            QuadricTerm::new(
                self.quadric_patches.clone(),
                mesh_k.num_vertices(),
                mean_area,
                self.params.quadric_weight,
            )
        });
        let problem: Box<dyn LeastSquares + '_> = match self.params.scheme {
            Scheme::Backward => Box::new(BackwardProblem {
                field: BackwardField::with_offsets(
                    mesh_k,
                    &field_k,
                    &|f| self.face_o_hat(step - 1, f, o_hat),
                    self.params.jacobian_vertices,
                    10.0 * sigma,
                ),
                mesh: mesh_k.clone(),
                topo: &self.topo,
                hinges,
                sharp_weight,
                kind: self.params.sharp_residual,
                sigma,
                tolerance: 0.02 * o_hat.abs() + 1e-4,
                quadric: quadric.clone(),
                quadric_rms: 0.0,
                quadric_tolerance: QUADRIC_TOLERANCE_SIGMAS * sigma,
            }),
            Scheme::Forward => Box::new(ForwardProblem {
                field: ForwardField::new(mesh_k, &field_k, o_hat, self.params.forward_stability),
                old: field_k,
                hinges,
                sharp_weight,
                kind: self.params.sharp_residual,
                num_vertices: mesh_k.num_vertices(),
            }),
        };
        // Start from the mitered displacement of every vertex (ours): LM then only corrects.
        let mut start = if self.params.mitered_start {
            self.miter.start(
                mesh_k,
                &self.topo,
                plane_step(sigma, o_hat),
                self.params.surface_miter,
            )
        } else {
            mesh_k.positions.clone()
        };
        if self.params.mitered_start && self.params.tangential_start {
            let delta = plane_step(sigma, o_hat);
            let crosses: Vec<DVec3> = (0..mesh_k.num_faces())
                .map(|f| mesh_k.face_cross(f))
                .collect();
            let moved = start.clone();
            let topo = &self.topo;
            let excess = |v: usize, b: usize| {
                let mv = moved[b] - mesh_k.positions[b];
                let face = topo
                    .find_edge(v as u32, b as u32)
                    .and_then(|e| topo.edge_faces(e).first().copied());
                face.and_then(|f| self.miter.sheet_normal(mesh_k, b, f, &crosses))
                    .map_or(DVec3::ZERO, |n| mv - n * delta)
            };
            carry_tangential(
                &self.topo,
                &self.roles,
                &mesh_k.positions,
                &mesh_k.vertex_normals(),
                &excess,
                &mut start,
            );
        }
        if let Some(g) = &self.groups {
            // Groups offset by a share of the step start from their share of the miter.
            let shares = self.plan_shares[step - 1].as_ref();
            for (v, (p, old)) in start.iter_mut().zip(&mesh_k.positions).enumerate() {
                let share = if g.fixed_vertex[v] {
                    0.0
                } else {
                    shares.map_or(1.0, |s| g.vertex_share(v, s, &self.topo))
                };
                *p = *old + (*p - *old) * share;
            }
        }
        let mut x: Vec<f64> = start.iter().flat_map(|p| p.to_array()).collect();
        // Quadric parameters follow the positions, fitted to the start positions.
        if let Some(q) = &quadric {
            x.extend(q.initial_params(&start));
        }
        let options = LmOptions {
            max_iterations: self.params.max_lm_iterations,
            lambda: self.lambda,
            max_step: MAX_STEP_SIGMAS * sigma,
            linear_solver: self.params.solver(),
            ..LmOptions::default()
        };
        Ok(StepSystem {
            problem,
            start: x,
            lm_options: options,
        })
    }

    /// Expected offset of face `f`'s sample in planned step `k` of reference `o_hat`.
    pub(super) fn face_o_hat(&self, k: usize, f: usize, o_hat: f64) -> f64 {
        let (Some(g), Some(Some(shares))) = (&self.groups, self.plan_shares.get(k)) else {
            return o_hat;
        };
        let share = shares.get(&g.face_group[f]).copied().unwrap_or(0.0);
        if share == 1.0 {
            o_hat
        } else {
            let sigma = self.params.sigma;
            o_hat_for(sigma, plane_step(sigma, o_hat) * share)
        }
    }
}

/// The patches whose primitives guide the mitered start: the input's own
/// (one id per face), else, with the mitered start, its regions bounded by
/// feature edges (dihedral angle above `params.feature_angle`), the patches
/// `--segment` makes. Without the mitered start (the paper's scheme, for
/// comparison) a mesh without patch ids keeps none.
///
/// Why a mesh without patch ids gets them here (ours): without
/// primitives every vertex of an STL or OFF export takes the facets' miter,
/// whose least squares over the facets drifts step after step, so its
/// planes stop being planes. On the prepared featuretype export at +2% the
/// bottom rims of its through holes ended at a height spread (standard
/// deviation) of 4.2e-4 instead of 0, and the faces next to them turned by
/// up to 27 degrees. The segments change nothing else: the feature edges
/// and the relaxation's roles still come from the dihedral angles.
pub(super) fn miter_patches(
    unit: &TriMesh,
    topo: &Topology,
    params: &OffsetParams,
) -> Option<Vec<u32>> {
    match unit.patches.as_deref() {
        Some(ids) if ids.len() == unit.num_faces() => Some(ids.to_vec()),
        _ if params.mitered_start => Some(segment_by_features(unit, topo, params.feature_angle)),
        _ => None,
    }
}

/// The patches `ids` (one per face of `unit`, normalised units) that fit a
/// plane, sphere, cylinder or cone within [`DEFAULT_CLASSIFY_TOLERANCE`] of
/// the major axis, by id: their normal lines guide the mitered start.
pub(super) fn primitive_shapes(unit: &TriMesh, ids: &[u32]) -> BTreeMap<u32, Shape> {
    if ids.len() != unit.num_faces() {
        return BTreeMap::new();
    }
    classify_patches(unit, ids, DEFAULT_CLASSIFY_TOLERANCE)
        .into_iter()
        .filter(|p| {
            p.relative_rms
                .is_some_and(|r| r <= DEFAULT_CLASSIFY_TOLERANCE)
        })
        .filter_map(|p| {
            let shape = p.fit?.shape;
            (shape.kind() != SurfaceKind::Quadric).then_some((p.id, shape))
        })
        .collect()
}
