//! Acceleration structures: one SAH builder whose output is a binary BVH,
//! converted to the compact 4-wide BVH.
