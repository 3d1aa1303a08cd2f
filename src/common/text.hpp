// Small text helpers shared by the library's messages and file-name checks (private).
#pragma once

#include <cctype>
#include <filesystem>
#include <sstream>
#include <string>

namespace blobtex::detail {

// A path's extension in lower case, dot included ("" without one): ".PNG" is a PNG too.
inline std::string lower_extension(const std::filesystem::path& path) {
  std::string ext = path.extension().string();
  for (char& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext;
}

// A number as a stream prints it (6 significant digits): "2", "0.5", "3.99619".
inline std::string short_number(double x) {
  std::ostringstream s;
  s << x;
  return s.str();
}

}  // namespace blobtex::detail
