// Typed, pointer-tracking reading of a parsed JSON document (private to the scene loader).
// Every getter either returns a validated value or throws InputError "file: /pointer: message".
#pragma once

#include "blobtex/common.hpp"

#include <nlohmann/json.hpp>

#include <filesystem>
#include <initializer_list>
#include <optional>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace blobtex::scene_detail {

using json = nlohmann::json;

// The file being read: its name as given (for messages) and its folder (for relative paths).
struct Source {
  std::string file;
  std::filesystem::path folder;
};

// Parses `text` (comments allowed). Syntax errors → "file:line:column: syntax error: …";
// duplicate keys and out-of-range numbers → "file: /pointer: …"; nesting deeper than
// `max_bracket_depth` is refused before the parser sees it.
json parse_document(std::string_view text, const Source& source, int max_bracket_depth);

std::string pointer_token(std::string_view key);        // RFC 6901 escaping of one key
std::string describe(const json& value);                 // "-1", "\"abc\"", "an object", …
std::string format_number(double d);                     // as a stream prints it: "1", "0.5", "1e+12"
std::string quoted_list(const std::vector<std::string_view>& words);  // "\"a\", \"b\""
// The closest word to `word` (small edit distance), or empty when none is close.
std::string_view closest(std::string_view word, const std::vector<std::string_view>& words);
// " (did you mean \"w\"?)" for the closest word to `word`, or empty when none is close.
std::string did_you_mean(std::string_view word, const std::vector<std::string_view>& words);

class Object;

// A JSON value and its pointer. Holds a reference into the document: the document outlives it.
class Value {
 public:
  Value(const Source& source, const json& value, std::string pointer)
      : source_(&source), value_(&value), pointer_(std::move(pointer)) {}

  const json& raw() const { return *value_; }
  const std::string& pointer() const { return pointer_; }
  const Source& source() const { return *source_; }
  [[noreturn]] void fail(const std::string& message) const;

  bool is_object() const { return value_->is_object(); }
  bool is_array() const { return value_->is_array(); }
  bool is_number() const { return value_->is_number(); }
  bool is_string() const { return value_->is_string(); }

  double number() const;                          // any finite number
  double positive() const;                        // > 0
  double non_negative() const;                    // ≥ 0
  double nonzero() const;                         // ≠ 0
  long long integer(long long min, long long max) const;  // integral value in [min, max]
  bool boolean() const;
  const std::string& string() const;
  Vec3 vec3() const;                              // [x, y, z], finite
  Vec3 direction() const;                         // non-zero [x, y, z], normalized
  Vec2 vec2() const;                              // [u, v], finite
  Color color() const;                            // "#rrggbb"

  // One of the named values, e.g. choice<Kernel>({{"wyvill", Kernel::wyvill}, …}).
  template <class E>
  E choice(std::initializer_list<std::pair<std::string_view, E>> options) const {
    std::vector<std::string_view> names;
    for (const auto& [name, value] : options) names.push_back(name);
    const std::string& s = checked_choice(names);
    for (const auto& [name, value] : options)
      if (name == s) return value;
    fail("unreachable");
  }

  // The elements of an array with at least `min_count` elements.
  std::vector<Value> elements(std::size_t min_count = 0) const;
  Value element(std::size_t index) const;
  // This value as an object with only the given keys (else: "unknown key").
  Object object(std::vector<std::string_view> allowed) const;

 private:
  const std::string& checked_choice(const std::vector<std::string_view>& names) const;

  const Source* source_;
  const json* value_;
  std::string pointer_;
};

// A JSON object whose keys were checked against the allowed ones.
class Object {
 public:
  Object(const Value& value, std::vector<std::string_view> allowed);

  const Value& value() const { return value_; }
  const std::string& pointer() const { return value_.pointer(); }
  [[noreturn]] void fail(const std::string& message) const { value_.fail(message); }

  bool has(std::string_view key) const;
  std::optional<Value> find(std::string_view key) const;
  Value required(std::string_view key) const;     // "missing required key" when absent
  // The keys of the given list that are present, in list order.
  std::vector<std::string_view> present(const std::vector<std::string_view>& keys) const;
  // Refuses `key` together with any of `others` (both present).
  void exclusive(std::string_view key, const std::vector<std::string_view>& others) const;

 private:
  Value value_;
};

}  // namespace blobtex::scene_detail
