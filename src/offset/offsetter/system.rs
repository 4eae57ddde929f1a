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
        let kind = self.params.solve.sharp_residual;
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
        let hinges = if self.params.solve.sharp {
            self.hinges.as_slice()
        } else {
            &[]
        };
        // Hinge rows in length units: the angle's change times the edge's
        // length is how far the far side of the edge swings.
        let root = self.params.solve.sharp_weight.sqrt();
        let hinge_weights: Vec<f64> = hinges
            .iter()
            .map(|h| root * mesh_k.positions[h.a as usize].distance(mesh_k.positions[h.b as usize]))
            .collect();
        let mean_area = mesh_k.total_area() / mesh_k.num_faces() as f64;
        let quadric = (!self.quadric_patches.is_empty()).then(|| {
            QuadricTerm::new(
                self.quadric_patches.clone(),
                mesh_k.num_vertices(),
                mean_area,
                self.params.solve.quadric_weight,
            )
        });
        let miter = self.mitered_positions(step, mesh_k, o_hat);
        let (problem, sharp_targets): (Box<dyn LeastSquares + '_>, usize) =
            match self.params.solve.scheme {
                Scheme::Backward => {
                    let mut field = BackwardField::with_offsets(
                        mesh_k,
                        &field_k,
                        &self.side_values(mesh_k)?,
                        &|f| self.face_o_hat(step - 1, f, o_hat),
                        self.params.solve.jacobian_vertices,
                        10.0 * sigma,
                    );
                    let changed = if self.params.solve.crease_targets {
                        let sharp = TriMesh {
                            positions: miter.clone(),
                            faces: mesh_k.faces.clone(),
                            patches: None,
                        };
                        let ideal =
                            SmoothedWindingNumber::new(&sharp, sigma, FieldOptions::offsetting())?
                                .values(&field.samples);
                        field.set_sharp_targets(&ideal)
                    } else {
                        0
                    };
                    let problem = BackwardProblem {
                        field,
                        mesh: mesh_k.clone(),
                        start_positions: mesh_k.positions.clone(),
                        topo: &self.topo,
                        hinges,
                        hinge_weights,
                        kind: self.params.solve.sharp_residual,
                        sigma,
                        tolerance: 0.02 * o_hat.abs() + 1e-4,
                        quadric: quadric.clone(),
                        quadric_rms: 0.0,
                        quadric_tolerance: QUADRIC_TOLERANCE_SIGMAS * sigma,
                        start_normals: mesh_k.face_crosses(),
                        folded: Vec::new(),
                        allowed: self.params.guard.untangle.then_some(&self.allowed),
                    };
                    (Box::new(problem), changed)
                }
                Scheme::Forward => (
                    Box::new(ForwardProblem {
                        field: ForwardField::new(
                            mesh_k,
                            &field_k,
                            o_hat,
                            self.params.solve.forward_stability,
                        ),
                        old: field_k,
                        hinges,
                        hinge_weights,
                        kind: self.params.solve.sharp_residual,
                        num_vertices: mesh_k.num_vertices(),
                    }),
                    0,
                ),
            };
        // The sharp offset is the start where it is embedded: a start the
        // solve cannot take (a fold, a new intersection) would end it at once.
        let start = if self.params.start.kind == Start::Miter && self.embedded(mesh_k, &miter)? {
            miter
        } else {
            mesh_k.positions.clone()
        };
        // Quadric parameters follow the positions, fitted to the start positions.
        let extra = quadric
            .as_ref()
            .map_or_else(Vec::new, |q| q.initial_params(&start));
        let options = LmOptions {
            max_iterations: self.params.solve.max_lm_iterations,
            lambda: self.lambda,
            radius: TRUST_RADIUS_SIGMAS * sigma,
            max_radius: MAX_TRUST_RADIUS_SIGMAS * sigma,
            linear_solver: self.params.solver(),
            min_relative_gain: MIN_RELATIVE_GAIN,
            ..LmOptions::default()
        };
        Ok(StepSystem {
            problem,
            frames: self
                .miter
                .sheet_normals(mesh_k)
                .iter()
                .map(|n| sheet_frame(n))
                .collect(),
            start,
            extra,
            lm_options: options,
            sharp_targets,
        })
    }

    /// The plain winding number just off each face of `mesh_k` on either
    /// side ([`side_values`]). A single closed, consistently oriented part
    /// that encloses a positive volume and meets itself nowhere (the guard
    /// knows of no intersecting pair) has 0 outside and 1 inside exactly,
    /// so it gets [`SideValues::CLOSED`] without evaluating a field. Why:
    /// on prepared joint that field took 0.3 s of a 7 s step.
    pub(super) fn side_values(&self, mesh_k: &TriMesh) -> Result<Vec<SideValues>, OffsetError> {
        let topo = &self.topo;
        let embedded_part = self.params.guard.untangle
            && self.allowed.num_face_pairs() == 0
            && topo.num_components() == 1
            && topo.is_closed()
            && topo.is_manifold()
            && topo.is_consistently_oriented()
            && mesh_k.signed_volume() > 0.0;
        if embedded_part {
            return Ok(vec![SideValues::CLOSED; mesh_k.num_faces()]);
        }
        plain_side_values(mesh_k)
    }

    /// The step's sharp offset: every vertex where its smooth sheets, each
    /// moved by the step's distance, meet (`mitered_start.rs`), with each
    /// group's share of the step when groups have their own distances.
    fn mitered_positions(&self, step: usize, mesh_k: &TriMesh, o_hat: f64) -> Vec<DVec3> {
        let sigma = self.params.sigma;
        let mut start = self.miter.start(
            mesh_k,
            &self.topo,
            plane_step(sigma, o_hat),
            self.params.start.surface_miter,
        );
        if let Some(g) = &self.groups {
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
        start
    }

    /// Whether `positions` (of `mesh_k`'s vertices) turn no face over and
    /// make no intersection the step may not keep.
    fn embedded(&self, mesh_k: &TriMesh, positions: &[DVec3]) -> Result<bool, OffsetError> {
        let moved = TriMesh {
            positions: positions.to_vec(),
            faces: mesh_k.faces.clone(),
            patches: None,
        };
        let allowed = self.params.guard.untangle.then_some(&self.allowed);
        Ok(invalid_vertices(&moved, &self.topo, &mesh_k.face_crosses(), allowed)?.is_empty())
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
        _ => Some(segment_by_features(unit, topo, params.feature_angle)),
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

/// [`side_values`] from the plain winding number of `mesh` (the field at
/// [`PLAIN_GWN_SIGMA`], accepting clusters at [`SIGN_FIELD_BETA`]).
pub(super) fn plain_side_values(mesh: &TriMesh) -> Result<Vec<SideValues>, OffsetError> {
    let plain = SmoothedWindingNumber::new(
        mesh,
        PLAIN_GWN_SIGMA,
        FieldOptions {
            beta: SIGN_FIELD_BETA,
            ..FieldOptions::default()
        },
    )?;
    Ok(side_values(mesh, &plain))
}
