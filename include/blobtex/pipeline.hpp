// The whole job, scene to outputs, as library calls (the CLI is a thin shell over these).
#pragma once

#include "blobtex/atlas.hpp"
#include "blobtex/common.hpp"
#include "blobtex/field.hpp"
#include "blobtex/mesh.hpp"
#include "blobtex/render.hpp"
#include "blobtex/scene.hpp"
#include "blobtex/texturing.hpp"

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace blobtex {

// Settings of build_textured_mesh.
struct PipelineSettings {
  double time = 0;                   // scene time t
  std::optional<int> resolution;     // overrides mesh.resolution
  std::optional<int> refine;         // overrides mesh.refine (fault refinement levels)
  bool texture = true;               // compute texture coordinates (needs `texturing`)
  bool record_paths = false;         // keep particle trajectories
  int path_every = 1;                // with record_paths: keep every K-th vertex's path
  Progress progress;                 // 0…0.5 polygonizing, 0.5…1 texturing
};

// Wall-clock seconds per stage.
struct StageTimes {
  double field = 0, polygonize = 0, creases = 0, texture = 0, refine = 0, render = 0, write = 0;
};

// A polygonized, textured surface at one time.
struct TexturedMesh {
  double time = 0;                   // the scene time it was built at (PipelineSettings::time)
  TriangleMesh mesh;                 // uvs filled when textured
  bool textured = false;
  bool periodic = false;             // the support's u wraps (sphere, cylinder, torus)
  bool poles = false;                // the support is a sphere: u means nothing at v = 0, 1
  bool periodic_v = false;           // the support's v wraps too (torus)
  TexturingResult texturing;         // outcomes, counts, paths (refinement's particles included)
  FaultStats faults;                 // what fault refinement added
  CreaseStats creases;               // what crease refinement added (mesh.creases)
  PolygonizeStats polygonize;
  StageTimes times;
  Aabb bounds;                       // of the polygonizer's box
};

// Polygonizes the scene's surface at `settings.time`, puts its sharp creases on the mesh
// (refine_creases, mesh.creases), textures its vertices and refines the triangles across faults
// of the mapping (refine_faults, mesh.refine levels).
TexturedMesh build_textured_mesh(const Scene& scene, const PipelineSettings& settings);

// The stretch of a textured mesh's map as its renders and files show it: for one uv set, over the
// mesh with its crease vertices split per side (each side's own uv; split_creases) and the
// triangles fault refinement left across a fault counted apart; for a color blend, one entry per
// layer (measure_layer_stretch). Empty when the mesh is not textured.
std::vector<StretchMeasures> texture_stretch(const TexturedMesh& mesh);

// Why particles of `mesh` were lost, when the scene shows a likely cause, else "" (single,
// transform-blend): a plane support with the surface on both sides of it and a direction other
// than inward (auto sends the particles behind it away); else a surface with handles (genus ≥ 1,
// from its Euler characteristic) on one sphere, cylinder or plane support, which no flow maps
// without faults; a torus support can (for several handles, or a ring among other primitives:
// color-blend with a torus on each ring). Under color-blend: the parts that lost them, most first.
std::string lost_particles_hint(const Scene& scene, const TexturedMesh& mesh);
// The same for a surface rendered without a mesh (the ray tracer's, at `time`, whose particles
// came out as `counts`): only when some were lost, it meshes the surface as build_textured_mesh
// does (scene.mesh), so that both renderers name the same cause.
std::string lost_particles_hint(const Scene& scene, double time, const TraceCounts& counts);

// A warning about `mesh`'s surface, without the "warning:" prefix, else "": it is empty (the field
// does not reach iso inside the mesh grid), or open where it reaches the scene's mesh.bounds.
std::string surface_warning(const Scene& scene, const TexturedMesh& mesh);
// Warnings, without the "warning:" prefix, about textures that cannot wrap their support's seam:
// on a support whose u wraps (sphere, cylinder, capsule, torus; a torus's v too), a texture
// under `repeat` (`mirror`) shows no seam only when its placement steps the seam by whole
// periods (even ones), which takes a whole-number scale along u and a rotation that is a multiple
// of 90° (a checker of an even number of cells passes by whole pairs of cells). One per support
// and texture pair (color-blend: each part's), checked at the placement and, for keyed textures,
// at each key and a quarter, half and three quarters of the way to the next; a step that is
// whole periods at two of those times but changes between them (it passes through fractions)
// is named too. `clamp`, `border` (which do not repeat) and `solid` are not checked.
std::vector<std::string> texture_seam_warnings(const Scene& scene);

// Warnings about used image textures whose file has an alpha channel that is dropped (no
// `border` color to composite it over): their transparent texels show whatever color they store.
std::vector<std::string> texture_alpha_warnings(const Scene& scene);

// Warnings about consecutive keys (of a node, or a support) whose rotations lie 180° or more
// apart as written (their quaternions' dot product ≤ 0): slerp takes the shorter arc (DESIGN §2),
// so 0° to 360° does not turn at all and 0° to 270° turns 90° back. Names both keys' pointers.
std::vector<std::string> keyframe_warnings(const Scene& scene);

// The same for the ray tracer's image at `time`, which shows the surface whole (past any bounds):
// only when no ray hit the surface (`hits`), it meshes the surface to tell an empty one.
std::string surface_warning(const Scene& scene, double time, long long hits);

// The rasterizer's input for a textured mesh: one layer per uv set of mesh.texturing, with its
// texture from `textures` (load_textures) placed as it is there (textures_at places keyed ones
// at mesh.time, as render_textured_mesh and the exports do); no overlays. Throws InputError for
// a layer whose texture the scene does not define.
RasterInput raster_input(const Scene& scene, const TexturedMesh& mesh, const TextureSet& textures);

// Renders the textured mesh with the rasterizer (trajectories drawn over it when recorded).
Image render_textured_mesh(const Scene& scene, const TexturedMesh& mesh, int width, int height,
                           const Progress& progress = {}, RenderStats* stats = nullptr);
// The same with the scene's textures already built (load_textures), so that many frames of one
// scene build them once.
Image render_textured_mesh(const Scene& scene, const TexturedMesh& mesh, const TextureSet& textures, int width,
                           int height, const Progress& progress = {}, RenderStats* stats = nullptr);

// What export_textured_mesh wrote: the file's own counts (seam splits and atlas charts add
// vertices to the surface's).
struct MeshFile {
  std::size_t vertices = 0, triangles = 0;
  int uv_sets = 0;                        // texture coordinates a vertex (a color-blend PLY: one a layer)
  int image_width = 0, image_height = 0;  // the texture image embedded or written beside it (0: none)
  bool atlas = false;                     // that image is a baked atlas (color-blend to .glb/.obj)
  std::filesystem::path image_file;       // where that image was written (.obj, .ply); empty: embedded or none
};

// How export_textured_mesh writes a mesh.
struct MeshExportSettings {
  AtlasSettings atlas;  // sizes the baked atlas (only color-blend to .obj/.glb bakes one)
  // Turn the vertex data (positions and normals) so that the camera's up is +Y, the up of most
  // tools that read OBJ and PLY. Off: scene coordinates (a .glb's node then carries the turn).
  bool y_up = false;
  // An .obj's or .ply's texture image (one uv set; a baked atlas always goes beside its mesh) is
  // written to this file, in the mesh's folder, instead of <stem>_texture.png; with
  // `write_texture` false it is only named (another call writes it): the frames of a mesh
  // sequence share one image.
  std::optional<std::filesystem::path> texture_file;
  bool write_texture = true;
  // .glb only: KHR_mesh_quantization (a required extension): positions as 16-bit integers on the
  // mesh's box, scaled back by its node; normals as bytes; uvs as 16-bit integers, on their own
  // box where they leave [0, 1] (KHR_texture_transform, then required too, maps them back; floats
  // where 16 bits would step more than a quarter texel). About a third smaller (the demo: 36%);
  // positions within 1/65 534 of the box's largest side.
  bool quantize = false;
};

// Writes the mesh by extension: .obj (+ .mtl and the texture image beside it when textured),
// .ply (u v and s t vertex properties, and the texture image beside it named by a TextureFile
// comment, when textured), .glb (texture embedded; its node turns the
// camera's up to glTF's +Y). Seam vertices are split first, then the uvs take the texture's
// placement (UvPlacement) and the wrap goes to the format's sampler (docs/method.md §8). A
// color-blend mesh (one uv set and weight per primitive) goes to .ply as u<i> v<i> w<i>
// properties with the supports' (u,v); to .obj and .glb its layers are baked into one atlas
// image of charts (bake_atlas), sampled clamped and mipmapped. Returns
// what was written. Throws InputError for an unknown extension, RunError when writing fails.
MeshFile export_textured_mesh(const Scene& scene, const TexturedMesh& mesh, const std::filesystem::path& path,
                              const MeshExportSettings& settings = {});
// The same with the scene's textures already built (load_textures), for mesh sequences.
MeshFile export_textured_mesh(const Scene& scene, const TexturedMesh& mesh, const TextureSet& textures,
                              const std::filesystem::path& path, const MeshExportSettings& settings = {});
// Where export_textured_mesh writes the texture image of an .obj or .ply at `mesh`: beside it,
// named <stem>_texture.png, so that it never takes the name of a render of the same scene.
std::filesystem::path texture_image_path(const std::filesystem::path& mesh);
// The rotation export_textured_mesh applies with `y_up`: the shortest turn of the camera's up
// (the default camera's without one) to +Y.
Eigen::Quaterniond turn_up_to_y(const Scene& scene);
// Throws InputError, naming `path`, when export_textured_mesh would refuse it (an extension
// other than .obj, .ply and .glb): checked before meshing, so that no one waits for a mesh
// that cannot be written.
void check_mesh_format(const std::filesystem::path& path);
// Throws InputError unless `path` names a .png file (any case): renders are written as PNG, and a
// picture.jpg holding PNG data would mislead whatever opens it.
void check_image_format(const std::filesystem::path& path);

// Writes recorded trajectories as polylines: .obj (`l` elements) or .ply (edges).
// `turn` (optional) rotates the points, as MeshExportSettings::y_up does a mesh's (turn_up_to_y).
void export_trajectories(const std::vector<Trajectory>& trajectories, const std::filesystem::path& path,
                         const Eigen::Quaterniond* turn = nullptr);
// Throws InputError, naming `path`, when export_trajectories would refuse it (an extension other
// than .obj and .ply): checked before tracing.
void check_trajectory_format(const std::filesystem::path& path);

}  // namespace blobtex
