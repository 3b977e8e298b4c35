// POV-Ray 3.7 twin of scenes/whitted-pov.toml (perf/render.sh renders both):
// the same camera, spheres, plane, checker, point light and materials.
// POV-Ray's coordinates are left-handed, strahl's right-handed: z is
// mirrored, so that both images show the scene the same way round.
// Render: povray +Iperf/whitted.pov +W1024 +H768 +A0.1 +AM2 +R3 +WT<threads>
#version 3.7;
global_settings { assumed_gamma 1.0 max_trace_level 8 ambient_light rgb 1 }

camera {
  perspective
  location <0.3, 1.8, -7>
  look_at <-0.2, 0.9, 0>
  sky y
  // strahl's fov = 42 is vertical; POV-Ray's angle is horizontal:
  // 2 atan(tan(21 deg) * 4/3) = 54.17 degrees at 1024 x 768.
  right x * 4/3
  up y
  angle 54.17
}

background { color rgb <0.4, 0.55, 0.85> }

light_source { <-7, 7, -0.5> color rgb <1.0, 0.97, 0.9> }

plane {
  y, 0
  pigment { checker color rgb <0.95, 0.85, 0.15> color rgb <0.85, 0.12, 0.08> scale 0.8 }
  finish { ambient 0.12 diffuse 0.8 specular 0 phong 0 }
}

sphere {
  <0.55, 0.9, -1.7>, 0.9
  pigment { rgbf <1, 1, 1, 0.9> }
  finish { ambient 0 diffuse 0 phong 0.9 phong_size 300 reflection 0.08 }
  interior { ior 1.5 }
}

sphere {
  <-1.3, 1.1, 1.0>, 1.1
  pigment { rgb 1 }
  finish { ambient 0.02 diffuse 0.05 phong 0.8 phong_size 200 reflection 0.85 }
}
