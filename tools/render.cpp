#include "tools/render.hpp"

#include <spdlog/spdlog.h>

#include <stdexcept>

#include "data/frames.hpp"
#include "data/h5.hpp"
#include "sensors/camera.hpp"
#include "sensors/declarations.hpp"
#include "sim/model.hpp"
#include "sim/state.hpp"

namespace flume {
namespace {

// The cameras a run knows: those the run recorded (from its scene or a lab test), else the scene's.
std::vector<CameraDecl> declared_cameras(const h5::Group& root, const std::string& scene_text, const std::string& source) {
  std::vector<CameraDecl> out;
  if (root.has("instruments")) {
    const h5::Group inst = root.open_group("instruments");
    for (const std::string& id : inst.children()) {
      const h5::Group g = inst.open_group(id);
      if (g.attr_text("kind") != "camera") continue;
      for (const CameraDecl& c : parse_instruments(g.read_text("declaration"), source + ":/instruments/" + id, false).cameras)
        out.push_back(c);
    }
  }
  if (out.empty()) out = parse_instruments(scene_text, source, true).cameras;
  return out;
}

}  // namespace

int render_run(const std::string& run_path, const std::string& camera_id, const std::string& out_dir,
               FrameFormat format) {
  if (format == FrameFormat::none) throw std::invalid_argument("render: --frames none would write nothing");
  h5::File f = h5::File::open(run_path, false);
  const std::string scene_text = f.root().open_group("scene").read_text("text");
  const Model model = compile_model(parse_scene(scene_text, run_path + ":/scene/text"));
  const std::vector<CameraDecl> cameras = declared_cameras(f.root(), scene_text, run_path);
  const CameraDecl* decl = nullptr;
  std::string known;
  for (const auto& c : cameras) {
    if (c.id == camera_id) decl = &c;
    known += (known.empty() ? "" : ", ") + c.id;
  }
  if (!decl)
    throw SceneError(run_path, "camera", "no camera \"" + camera_id + "\" is declared in this run (" +
                                             (known.empty() ? "it declares none" : "it declares: " + known) + ")");
  const CameraRenderer renderer(*decl, model);
  clear_frames(out_dir, camera_id);
  const h5::Group snaps = f.root().open_group("snapshots");
  const std::vector<std::string> names = snaps.children();
  CameraFrame frame;
  double t_first = 0, t_last = 0;
  for (std::size_t k = 0; k < names.size(); ++k) {
    const h5::Group g = snaps.open_group(names[k]);
    State s = make_state(model, g.read_vec3("position_m"), g.read_doubles("radius_m"));
    const std::vector<Vec3> v = g.read_vec3("velocity_m_s");
    const std::vector<std::uint32_t> ids = g.read_uint32("id");
    if (v.size() != s.size() || ids.size() != s.size())
      throw h5::H5Error(run_path + ": snapshot " + names[k] + ": velocity_m_s, id and position_m differ in length");
    for (std::size_t p = 0; p < v.size(); ++p) s.set_velocity(Index(p), v[p]);
    s.id.assign(ids.begin(), ids.end());
    s.t_s = g.attr_double("time_s");
    (k == 0 ? t_first : t_last) = s.t_s;
    // The noise of the camera's own frame at this time, so a snapshot that falls on a frame tick
    // re-renders to the very frame the run made.
    renderer.render(s, std::llround(s.t_s * decl->fps), model.seed, frame);
    write_frame(out_dir, camera_id, std::int64_t(k), frame.image, format);
  }
  // Played at the snapshot rate; a frame per snapshot.
  const double fps = names.size() > 1 && t_last > t_first ? double(names.size() - 1) / (t_last - t_first) : 1.0;
  const auto n = int(names.size());
  write_frames_avi(out_dir, camera_id, n, fps, format);
  spdlog::info("rendered {} frames of camera {} to {}/{}/ and {}/{}.avi", n, camera_id, out_dir, camera_id, out_dir,
               camera_id);
  return n;
}

}  // namespace flume
