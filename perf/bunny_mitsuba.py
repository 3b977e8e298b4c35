#!/usr/bin/env python3
"""scenes/bunny-mitsuba.toml in Mitsuba 3, for perf/render.sh.

    python3 perf/bunny_mitsuba.py VARIANT THREADS OUT.exr [ROUNDS]

Builds the same scene (the bunny OBJ with the toml's scale and translation,
the floor as a large square, one point light, the camera, 1024 x 1024, 16
independent samples per pixel, the `direct` integrator with one light
sample and no BSDF sample: direct lighting from the point light, as strahl's
max_depth 0) and prints one line per round: `render SECONDS` (mi.render and
the evaluation of the image, not the scene load; the first llvm round also
compiles the kernel, so the best round is the fair one).
"""
import os
import sys
import time

import drjit as dr
import mitsuba as mi

variant, threads, out = sys.argv[1], int(sys.argv[2]), sys.argv[3]
rounds = int(sys.argv[4]) if len(sys.argv) > 4 else 3
mi.set_variant(variant)
dr.set_thread_count(threads)

here = os.path.dirname(os.path.abspath(__file__))
mesh = os.path.normpath(os.path.join(here, "..", "..", "shared", "meshes", "stanford-bunny.obj"))
T = mi.ScalarTransform4f
pi = 3.141592653589793

scene = mi.load_dict({
    "type": "scene",
    "integrator": {"type": "direct", "emitter_samples": 1, "bsdf_samples": 0},
    "sensor": {
        "type": "perspective",
        "fov_axis": "y",
        "fov": 32.0,
        "to_world": T().look_at(origin=[0.6, 1.5, 4.2], target=[0, 0.72, 0], up=[0, 1, 0]),
        "sampler": {"type": "independent", "sample_count": 16},
        "film": {"type": "hdrfilm", "width": 1024, "height": 1024,
                 "rfilter": {"type": "box"}, "pixel_format": "rgb"},
    },
    "light": {
        "type": "point",
        "position": [-3.0, 5.0, 3.0],
        # strahl: r_d <n,l> * 30 (1, 0.92, 0.8) / d^2; Mitsuba: rho / pi * I <n,l> / d^2.
        "intensity": {"type": "rgb", "value": [30 * pi, 30 * 0.92 * pi, 30 * 0.8 * pi]},
    },
    "bunny": {
        "type": "obj",
        "filename": mesh,
        "face_normals": False,
        "to_world": T().translate([0.17, -0.33, 0]) @ T().scale(10),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.75, 0.55, 0.4]}},
    },
    "floor": {
        "type": "rectangle",
        # The unit square in z = 0 turned to face +y, 1000 units across.
        "to_world": T().rotate([1, 0, 0], -90) @ T().scale(500),
        "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.3, 0.3, 0.3]}},
    },
})

for r in range(rounds):
    t0 = time.perf_counter()
    img = mi.render(scene, spp=16, seed=r)
    dr.eval(img)
    dr.sync_thread()
    t1 = time.perf_counter()
    print(f"render {t1 - t0:.3f}", flush=True)
# Writing the image hangs with a pool of one thread: give it more first.
dr.set_thread_count(max(threads, 2))
mi.Bitmap(img).write(out)
print("written", flush=True)
# Leave without the interpreter's teardown of Dr.Jit's thread pool, which
# can hang with one thread.
os._exit(0)
