// Fault refinement (refine_faults): the mesh stays watertight and on S, each new vertex has its
// own particle, a smooth map gains nothing, and the raster picture moves to the ray tracer's.
#include "blobtex/pipeline.hpp"
#include "blobtex/raytrace.hpp"
#include "blobtex/scene.hpp"

#include <gtest/gtest.h>
#include <tbb/global_control.h>

#include <cmath>

using namespace blobtex;

namespace {

// The demo's critter, whose field splits the particles' flow over the neck and the hump:
// faults where neighbouring vertices' particles reach distant parts of the support.
Scene critter(int refine) {
  return parse_scene(R"({"blobtex": 1,
    "textures": {"c": {"checker": {"cells": [16, 8], "colors": ["#f0f0f0", "#c03028"]}}},
    "model": {"blend": [
      {"segment": {"a": [-1.2, 0, 0], "b": [1.0, 0, 0], "radius": 2.0}},
      {"point": {"center": [1.9, 0, 0.5], "radius": 1.7}},
      {"point": {"center": [-0.2, 0, 0.8], "radius": 1.3}},
      {"point": {"center": [-2.1, 0, 0.3], "radius": 1.1}, "kernel": "wyvill"}]},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0.2], "radius": 3.2}}, "texture": "c"},
    "mesh": {"resolution": 64, "refine": )" + std::to_string(refine) + R"(}})",
                     "critter.json");
}

// Figure 2's four lumps under a checker: long faults between the lumps.
Scene lumps(int refine) {
  return parse_scene(R"({"blobtex": 1,
    "textures": {"c": {"checker": {"cells": [16, 8], "colors": ["#f0f0f0", "#2050c0"]}}},
    "model": {"blend": [
      {"point": {"center": [0, 0, 0], "radius": 2.0}},
      {"point": {"center": [-1.3, 0.2, 0.4], "radius": 1.5}},
      {"point": {"center": [1.2, -0.1, 0.5], "radius": 1.4}},
      {"point": {"center": [0.1, 0.3, 1.3], "radius": 1.2}}]},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0.4], "radius": 2.6}}, "texture": "c"},
    "mesh": {"resolution": 64, "refine": )" + std::to_string(refine) + R"(},
    "camera": {"eye": [0.8, -7.5, 2.6], "target": [0, 0, 0.45], "up": [0, 0, 1], "fov": 38},
    "image": {"width": 240, "height": 180, "samples": 1}})",
                     "lumps.json");
}

// A lone point blob in a concentric sphere: its particles go straight out, the map is smooth.
Scene lone_blob() {
  return parse_scene(R"({"blobtex": 1, "textures": {"c": {"checker": {"cells": [16, 8]}}},
    "model": {"point": {"center": [0, 0, 0], "radius": 1}},
    "texturing": {"support": {"sphere": {"center": [0, 0, 0], "radius": 1.5}}, "texture": "c"},
    "mesh": {"resolution": 40}})",
                     "blob.json");
}

// Pixels whose color differs from the other image's by more than 0.25 in some channel.
long differing_pixels(const Image& a, const Image& b) {
  long n = 0;
  for (int y = 0; y < a.height; ++y)
    for (int x = 0; x < a.width; ++x) n += (a.at(x, y) - b.at(x, y)).cwiseAbs().maxCoeff() > 0.25f;
  return n;
}

}  // namespace

TEST(FaultRefinement, KeepsTheMeshWatertightOrientedAndOnTheSurface) {
  const Scene plain = critter(0), refined = critter(4);
  const TexturedMesh a = build_textured_mesh(plain, {}), b = build_textured_mesh(refined, {});
  EXPECT_EQ(a.faults.vertices_added, 0);
  ASSERT_GT(b.faults.vertices_added, 50);  // the critter has faults: the checks below can fail
  EXPECT_EQ(b.faults.split, b.faults.vertices_added);
  EXPECT_GE(b.faults.tested, b.faults.split);
  const MeshMeasures ma = measure(a.mesh), mb = measure(b.mesh);
  EXPECT_EQ(mb.vertices, ma.vertices + b.faults.vertices_added);
  EXPECT_EQ(mb.boundary_edges, 0);
  EXPECT_EQ(mb.nonmanifold_edges, 0);
  EXPECT_EQ(mb.components, ma.components);
  EXPECT_EQ(mb.euler_characteristic, ma.euler_characteristic);
  // Splitting flat triangles keeps area and volume; the new vertices sit on S, slightly off
  // the old chords, so the two change by far less than the polygonizer's own error.
  EXPECT_NEAR(mb.area, ma.area, 1e-3 * ma.area);
  EXPECT_NEAR(mb.volume, ma.volume, 1e-3 * ma.volume);
  const Field field(refined.model, refined.iso, 0);
  for (std::size_t v = a.mesh.positions.size(); v < b.mesh.positions.size(); ++v) {
    ASSERT_NEAR(field.value(b.mesh.positions[v]), refined.iso, 1e-8) << v;
    ASSERT_NEAR(b.mesh.normals[v].norm(), 1.0, 1e-12) << v;
    const Vec3 g = field.sample(b.mesh.positions[v]).gradient;
    ASSERT_GT(-g.normalized().dot(b.mesh.normals[v]), 1 - 1e-12) << v;
  }
  // The old vertices and their uvs are untouched, and every array grew together.
  for (std::size_t v = 0; v < a.mesh.positions.size(); ++v) {
    ASSERT_EQ(a.mesh.positions[v], b.mesh.positions[v]);
    ASSERT_EQ(a.mesh.uvs[v], b.mesh.uvs[v]);
  }
  EXPECT_EQ(b.mesh.uvs.size(), b.mesh.positions.size());
  EXPECT_EQ(b.texturing.outcomes.size(), b.mesh.positions.size());
  EXPECT_EQ(b.texturing.counts.particles(), a.texturing.counts.particles() + b.faults.tested);
}

TEST(FaultRefinement, EachNewVertexHasTheUvOfItsOwnParticle) {
  const Scene scene = critter(3);
  const TexturedMesh t = build_textured_mesh(scene, {});
  const std::size_t first = t.mesh.positions.size() - static_cast<std::size_t>(t.faults.vertices_added);
  ASSERT_GT(t.faults.vertices_added, 0);
  const Field field(scene.model, scene.iso, 0);
  const std::span<const Vec3> added(t.mesh.positions.data() + first, t.mesh.positions.size() - first);
  const TexturingResult fresh = compute_texture_coordinates(scene, field, 0, added);
  for (std::size_t k = 0; k < added.size(); ++k) ASSERT_EQ(fresh.layers[0].uvs[k], t.mesh.uvs[first + k]) << k;
}

TEST(FaultRefinement, ASmoothMapGainsNothing) {
  const TexturedMesh t = build_textured_mesh(lone_blob(), {});
  EXPECT_EQ(t.faults.vertices_added, 0);
  EXPECT_EQ(t.faults.levels, 0);
}

TEST(FaultRefinement, TheSameOnOneThreadAsOnTwo) {
  const Scene scene = critter(4);
  TexturedMesh one, two;
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 1);
    one = build_textured_mesh(scene, {});
  }
  {
    tbb::global_control limit(tbb::global_control::max_allowed_parallelism, 2);
    two = build_textured_mesh(scene, {});
  }
  ASSERT_EQ(one.mesh.positions, two.mesh.positions);
  ASSERT_EQ(one.mesh.triangles, two.mesh.triangles);
  ASSERT_EQ(one.mesh.uvs, two.mesh.uvs);
}

TEST(FaultRefinement, BringsTheRasterPictureToTheRayTracers) {
  // The ray tracer sends a particle per pixel, so it shows the faults as they are. Without
  // refinement the raster smears shards across every triangle that straddles one.
  const Scene plain = lumps(0), refined = lumps(4);
  const Image ray = render_ray_traced(plain, 0, 240, 180).image;
  const Image before = render_textured_mesh(plain, build_textured_mesh(plain, {}), 240, 180);
  const Image after = render_textured_mesh(refined, build_textured_mesh(refined, {}), 240, 180);
  const long wrong_before = differing_pixels(before, ray), wrong_after = differing_pixels(after, ray);
  RecordProperty("wrong_before", static_cast<int>(wrong_before));
  RecordProperty("wrong_after", static_cast<int>(wrong_after));
  EXPECT_GT(wrong_before, 40);  // there is something to repair
  EXPECT_LT(wrong_after, wrong_before * 2 / 3);
}

TEST(FaultRefinement, NoLevelStartsPastTheBudget) {
  const Scene scene = critter(0);
  const TexturedMesh base = build_textured_mesh(scene, {});
  const Field field(scene.model, scene.iso, 0);
  FaultRefinement settings;
  settings.levels = 6;
  TexturedMesh unlimited = base;
  const FaultStats all = refine_faults(scene, field, 0, unlimited.mesh, unlimited.texturing, settings);
  ASSERT_GT(all.levels, 1);  // the budget below has levels to stop
  settings.budget = 0;       // the first level runs, none after it
  TexturedMesh one = base;
  const FaultStats first = refine_faults(scene, field, 0, one.mesh, one.texturing, settings);
  EXPECT_EQ(first.levels, 1);
  EXPECT_GT(first.vertices_added, 0);
  EXPECT_LT(first.vertices_added, all.vertices_added);
}

TEST(FaultRefinement, LostParticlesNeitherStartNorMakeASplit) {
  // The segment scene loses a few particles where its support is tangent to the flow.
  const Scene scene = load_scene(std::string(BLOBTEX_SOURCE_DIR) + "/scenes/primitives/segment.json");
  const TexturedMesh t = build_textured_mesh(scene, {});
  ASSERT_GT(t.texturing.counts.lost, 0);  // there are lost particles to avoid
  const std::size_t first = t.mesh.positions.size() - static_cast<std::size_t>(t.faults.vertices_added);
  for (std::size_t v = first; v < t.mesh.positions.size(); ++v) ASSERT_NE(t.texturing.outcomes[v], Outcome::lost) << v;
  // A lost vertex keeps every edge it had: none of its neighbours is new.
  for (const auto& tri : t.mesh.triangles)
    for (int c = 0; c < 3; ++c)
      if (t.texturing.outcomes[tri[c]] == Outcome::lost) {
        for (int d = 0; d < 3; ++d) EXPECT_LT(static_cast<std::size_t>(tri[d]), first);
      }
}
