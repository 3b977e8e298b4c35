//! The oracle: every ray against every triangle. Ties in `t` go to the lower
//! triangle number, so the answer is a function of the mesh and the ray.

use super::Intersector;
use crate::geometry::{TriangleMesh, TriangleTest};
use crate::math::{Hit, Ray};
use std::marker::PhantomData;

/// Brute force over a mesh with triangle test `T`.
pub struct Brute<'m, T: TriangleTest> {
    /// The mesh, tested triangle by triangle.
    pub mesh: &'m TriangleMesh,
    _t: PhantomData<T>,
}

impl<'m, T: TriangleTest> Brute<'m, T> {
    /// The oracle over `mesh`.
    pub fn new(mesh: &'m TriangleMesh) -> Self {
        Brute {
            mesh,
            _t: PhantomData,
        }
    }
}

impl<T: TriangleTest> Intersector for Brute<'_, T> {
    type Test = T;

    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit {
        if !ray.is_valid() {
            return Hit::MISS;
        }
        let r = T::setup(ray);
        let mut best = Hit::MISS;
        let mut tmax = ray.tmax;
        for i in 0..self.mesh.len() {
            if let Some((t, u, v)) = T::intersect(&r, self.mesh.triangle(i), tmax)
                && best.closer(t, i as u32)
            {
                {
                    best = Hit {
                        t,
                        prim: i as u32,
                        u,
                        v,
                    };
                    tmax = t;
                    if ANY_HIT {
                        return best;
                    }
                }
            }
        }
        best
    }
}
