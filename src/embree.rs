//! Embree 3 as the reference tracer (feature `embree`).
