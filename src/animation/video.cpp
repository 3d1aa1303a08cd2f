// Video assembly through the ffmpeg binary (issue 6): MP4 (H.264) or a palette GIF.
#include "blobtex/animation.hpp"

#include <fcntl.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

extern char** environ;

namespace blobtex {
namespace fs = std::filesystem;

std::optional<fs::path> find_ffmpeg() {
  const char* path = std::getenv("PATH");
  if (!path) return std::nullopt;
  std::stringstream dirs(path);
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    if (dir.empty()) dir = ".";
    const fs::path candidate = fs::path(dir) / "ffmpeg";
    std::error_code ec;
    if (fs::is_regular_file(candidate, ec) && ::access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return std::nullopt;
}

namespace {

// Runs argv[0] with stdin from /dev/null and stdout+stderr into `log`; returns the exit status.
int run_logged(const std::vector<std::string>& args, const fs::path& log) {
  std::vector<char*> argv;
  for (const std::string& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  pid_t pid = 0;
  const int rc = posix_spawn(&pid, argv[0], &actions, nullptr, argv.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) return -1;
  int status = 0;
  while (::waitpid(pid, &status, 0) < 0)
    if (errno != EINTR) return -1;
  return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + (WIFSIGNALED(status) ? WTERMSIG(status) : 0);
}

std::string last_line(const fs::path& file) {
  std::ifstream in(file);
  std::string line, last;
  while (std::getline(in, line))
    if (line.find_first_not_of(" \t\r") != std::string::npos) last = line;
  return last.empty() ? "no message" : last;
}

std::string lower(std::string s) {
  std::transform(s.begin(), s.end(), s.begin(), [](unsigned char c) { return std::tolower(c); });
  return s;
}

// ffmpeg's image2 pattern for the frames: '%' in the folder name must be doubled.
std::string input_pattern(const fs::path& dir) {
  std::string d = dir.string(), out;
  for (char c : d) {
    out += c;
    if (c == '%') out += '%';
  }
  return (fs::path(out) / "frame_%04d.png").string();
}

// 0xRRGGBB, as ffmpeg's colour options take it; components as the PNG frames store them.
std::string hex_color(const Color& c) {
  char text[16];
  const auto byte = [](float x) { return static_cast<int>(std::lround(std::clamp(x, 0.0f, 1.0f) * 255.0f)); };
  std::snprintf(text, sizeof text, "0x%02X%02X%02X", byte(c.x()), byte(c.y()), byte(c.z()));
  return text;
}

std::string fps_text(double fps) {
  std::ostringstream s;
  s.precision(10);
  s << fps;
  return s.str();
}

}  // namespace

void assemble_video(const fs::path& dir, int first, int count, double fps, const fs::path& out, const Color& pad) {
  const std::string ext = lower(out.extension().string());
  if (ext != ".mp4" && ext != ".gif")
    throw InputError(out.string() + ": unknown video format '" + out.extension().string() + "' (use .mp4 or .gif)");
  if (count < 1 || first < 0) throw InputError(out.string() + ": no frames to assemble");
  if (!(fps > 0) || fps > 1000) throw InputError(out.string() + ": frame rate must be in (0, 1000], got " + fps_text(fps));
  for (int i = first; i < first + count; ++i)
    if (!fs::is_regular_file(frame_path(dir, i))) throw InputError(frame_path(dir, i).string() + ": frame missing");
  const auto ffmpeg = find_ffmpeg();
  if (!ffmpeg)
    throw RunError("ffmpeg not found on PATH: it assembles the video (scripts/setup.sh installs Debian's ffmpeg); "
                   "the frames are in " + dir.string());

  const fs::path folder = out.parent_path().empty() ? fs::path(".") : out.parent_path();
  const std::string tag = ".tmp" + std::to_string(::getpid());
  const fs::path tmp = folder / ("." + out.filename().string() + tag + ext);
  const fs::path log = fs::temp_directory_path() / ("blobtex-ffmpeg" + tag + ".log");
  if (!fs::is_directory(folder)) throw RunError(out.string() + ": the folder does not exist");
  std::vector<std::string> args = {ffmpeg->string(), "-nostdin", "-y", "-loglevel", "error",
                                   "-framerate", fps_text(fps), "-start_number", std::to_string(first),
                                   "-i", input_pattern(dir), "-frames:v", std::to_string(count)};
  if (ext == ".mp4") {
    // H.264 in yuv420p needs even sides (padded in `pad`, so that the strip reads as background);
    // faststart puts the index first for streaming.
    args.emplace_back("-vf");
    args.push_back("pad=ceil(iw/2)*2:ceil(ih/2)*2:color=" + hex_color(pad));
    for (const char* a : {"-c:v", "libx264", "-pix_fmt", "yuv420p", "-crf", "20", "-movflags", "+faststart", "-f", "mp4"})
      args.emplace_back(a);
  } else {
    // One palette for the whole clip (from what changes), applied with light ordered dithering.
    for (const char* a : {"-filter_complex",
                          "[0:v]split[a][b];[a]palettegen=stats_mode=diff[p];"
                          "[b][p]paletteuse=dither=bayer:bayer_scale=4:diff_mode=rectangle",
                          "-loop", "0", "-f", "gif"})
      args.emplace_back(a);
  }
  args.push_back(tmp.string());
  const int status = run_logged(args, log);
  std::error_code ec;
  if (status != 0) {
    const std::string why = status < 0 ? "could not be started" : "exit " + std::to_string(status) + ": " + last_line(log);
    fs::remove(tmp, ec);
    fs::remove(log, ec);
    throw RunError(out.string() + ": ffmpeg failed (" + why + ")");
  }
  fs::remove(log, ec);
  fs::rename(tmp, out, ec);
  if (ec) {
    fs::remove(tmp, ec);
    throw RunError(out.string() + ": cannot write the video: " + ec.message());
  }
}

}  // namespace blobtex
