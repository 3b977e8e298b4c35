//! Kernels: the query interface every accelerator implements, the
//! brute-force oracle, and the parallel drivers over ray sets.

pub mod brute;
pub mod driver;
pub mod stream;

use crate::geometry::TriangleTest;
use crate::math::packet::{LANES, Packet, Packet8, Packet16, PacketLanes};
use crate::math::{Hit, Ray};
use wide::{f32x8, f32x16};

/// The query interface of every accelerator. Monomorphised: the triangle test
/// and the query kind are type and const parameters, so there is no `dyn` and
/// no branch on either in a kernel.
pub trait Intersector: Sync {
    /// The triangle test the structure was built for.
    type Test: TriangleTest;

    /// One body for both queries: with `ANY_HIT` the kernel returns at the
    /// first hit found (its `t` and id, not necessarily the closest) and does
    /// no ordering work.
    fn trace1<const ANY_HIT: bool>(&self, ray: &Ray) -> Hit;

    /// The closest hit of one ray.
    #[inline]
    fn first_hit(&self, ray: &Ray) -> Hit {
        self.trace1::<false>(ray)
    }

    /// Whether anything is hit with `tmin <= t <= tmax`.
    #[inline]
    fn any_hit(&self, ray: &Ray) -> bool {
        self.trace1::<true>(ray).is_hit()
    }

    /// A packet of 8 rays: `hits[l]` gets the answer of every valid lane `l`
    /// (invalid lanes are left untouched). The default traces the lanes one
    /// by one; structures with a packet kernel override it.
    fn trace8<const ANY_HIT: bool>(&self, p: &Packet8, hits: &mut [Hit; LANES]) {
        lane_by_lane::<_, _, ANY_HIT>(self, p, hits);
    }

    /// A packet of 16 rays, as [`Intersector::trace8`] for 8. The default
    /// traces the lanes one by one; the wide BVHs have a 16-wide kernel
    /// (the same generic body as their 8-wide one).
    fn trace16<const ANY_HIT: bool>(&self, p: &Packet16, hits: &mut [Hit; 16]) {
        lane_by_lane::<_, _, ANY_HIT>(self, p, hits);
    }

    /// Whether the structure has a 16-wide packet kernel (otherwise
    /// [`Intersector::trace16`] traces lane by lane).
    fn has_packet16(&self) -> bool {
        false
    }

    /// Whether [`Intersector::trace_group`] traces a group as one large
    /// packet (the packet drivers then hand it groups; otherwise one packet
    /// at a time, which measured faster than going through the group call).
    fn traces_groups(&self) -> bool {
        false
    }

    /// A group of [`GROUP`] packets traced together (a large packet: the
    /// packets share one traversal where the structure has such a kernel):
    /// `hits[g][l]` as [`Intersector::trace8`] gives for packet `g`. The
    /// default traces the packets one by one.
    fn trace_group<const ANY_HIT: bool>(
        &self,
        ps: &[Packet8; GROUP],
        hits: &mut [[Hit; LANES]; GROUP],
    ) {
        for (p, h) in ps.iter().zip(hits.iter_mut()) {
            self.trace8::<ANY_HIT>(p, h);
        }
    }
}

/// The valid lanes of a packet one ray at a time (the packet methods'
/// default for structures without a packet kernel).
fn lane_by_lane<A: Intersector + ?Sized, V: PacketLanes, const ANY_HIT: bool>(
    a: &A,
    p: &Packet<V>,
    hits: &mut [Hit],
) {
    let mut m = p.valid;
    while m != 0 {
        let l = m.trailing_zeros() as usize;
        m &= m - 1;
        hits[l] = a.trace1::<ANY_HIT>(&p.ray(l));
    }
}

/// A packet width the drivers trace at (`f32x8`, `f32x16`): how a packet
/// of that width is made from rays and handed to a structure, so that the
/// packet drivers are written once for both widths.
pub trait PacketWidth: PacketLanes {
    /// Pack up to `LANES` rays (the rest of the lanes invalid).
    fn pack(rays: &[Ray]) -> Packet<Self>;
    /// Trace a packet: `hits` has `LANES` entries.
    fn trace<A: Intersector + ?Sized, const ANY_HIT: bool>(
        a: &A,
        p: &Packet<Self>,
        hits: &mut [Hit],
    );
}

impl PacketWidth for f32x8 {
    #[inline(always)]
    fn pack(rays: &[Ray]) -> Packet8 {
        Packet8::new(rays)
    }
    #[inline(always)]
    fn trace<A: Intersector + ?Sized, const ANY_HIT: bool>(a: &A, p: &Packet8, hits: &mut [Hit]) {
        let hits: &mut [Hit; LANES] = hits.try_into().expect("8 answers for 8 lanes");
        a.trace8::<ANY_HIT>(p, hits);
    }
}

impl PacketWidth for f32x16 {
    #[inline(always)]
    fn pack(rays: &[Ray]) -> Packet16 {
        Packet16::new(rays)
    }
    #[inline(always)]
    fn trace<A: Intersector + ?Sized, const ANY_HIT: bool>(a: &A, p: &Packet16, hits: &mut [Hit]) {
        let hits: &mut [Hit; 16] = hits.try_into().expect("16 answers for 16 lanes");
        a.trace16::<ANY_HIT>(p, hits);
    }
}

/// Packets in a large packet ([`Intersector::trace_group`]): 32 rays.
pub const GROUP: usize = 4;
