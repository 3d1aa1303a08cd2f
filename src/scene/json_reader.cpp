#include "scene/json_reader.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <sstream>
#include <unordered_set>

namespace blobtex::scene_detail {

namespace {

// 1-based line and column (in characters, not UTF-8 bytes) of the byte at 0-based `offset`.
std::pair<long, long> line_column(std::string_view text, std::size_t offset) {
  offset = std::min(offset, text.size());
  long line = 1, column = 1;
  for (std::size_t i = 0; i < offset; ++i) {
    const unsigned char c = static_cast<unsigned char>(text[i]);
    if (c == '\n') {
      ++line;
      column = 1;
    } else if ((c & 0xC0) != 0x80) {  // not a UTF-8 continuation byte
      ++column;
    }
  }
  return {line, column};
}

// Messages are one line: control characters (from file names or keys) become '?'.
std::string one_line(std::string s) {
  for (char& c : s)
    if (static_cast<unsigned char>(c) < 0x20) c = '?';
  return s;
}

[[noreturn]] void fail_at(const Source& source, std::string_view text, std::size_t offset, const std::string& what) {
  const auto [line, column] = line_column(text, offset);
  throw InputError(one_line(source.file + ":" + std::to_string(line) + ":" + std::to_string(column) + ": " + what));
}

[[noreturn]] void fail_pointer(const Source& source, const std::string& pointer, const std::string& what) {
  throw InputError(one_line(source.file + ": " + (pointer.empty() ? "/" : pointer) + ": " + what));
}

// Counts bracket depth outside strings and comments, so that absurd nesting is refused
// before any recursive code (ours or the parser's) sees it.
void check_depth(std::string_view text, const Source& source, int max_depth) {
  enum { normal, string, line_comment, block_comment } state = normal;
  int depth = 0;
  for (std::size_t i = 0; i < text.size(); ++i) {
    const char c = text[i];
    switch (state) {
      case normal:
        if (c == '"') state = string;
        else if (c == '/' && i + 1 < text.size() && text[i + 1] == '/') state = line_comment, ++i;
        else if (c == '/' && i + 1 < text.size() && text[i + 1] == '*') state = block_comment, ++i;
        else if (c == '[' || c == '{') {
          if (++depth > max_depth)
            fail_at(source, text, i, "nested deeper than " + std::to_string(max_depth) + " levels of brackets");
        } else if (c == ']' || c == '}') {
          --depth;
        }
        break;
      case string:
        if (c == '\\') ++i;
        else if (c == '"') state = normal;
        break;
      case line_comment:
        if (c == '\n') state = normal;
        break;
      case block_comment:
        if (c == '*' && i + 1 < text.size() && text[i + 1] == '/') state = normal, ++i;
        break;
    }
  }
}

// Follows the parser's events to know the pointer of the value being read: used to refuse
// duplicate keys (nlohmann keeps the last silently) and to place number-overflow errors.
class PointerTracker {
 public:
  bool event(json::parse_event_t event, json& parsed) {
    using E = json::parse_event_t;
    switch (event) {
      case E::object_start: push(false); break;
      case E::array_start: push(true); break;
      case E::key: {
        Frame& f = frames_.back();
        f.key = parsed.get<std::string>();
        if (!f.keys.insert(f.key).second) {
          std::string dup = f.key;
          throw Duplicate{pointer(), dup};
        }
        break;
      }
      case E::object_end:
      case E::array_end:
        frames_.pop_back();
        advance();
        break;
      case E::value: advance(); break;
    }
    return true;
  }

  // The pointer of the value currently being parsed.
  std::string pointer() const {
    std::string p;
    for (const Frame& f : frames_) p += "/" + (f.array ? std::to_string(f.index) : pointer_token(f.key));
    return p;
  }

  struct Duplicate {
    std::string pointer, key;
  };

 private:
  struct Frame {
    bool array = false;
    std::size_t index = 0;
    std::string key;
    std::unordered_set<std::string> keys;
  };
  void push(bool array) {
    frames_.emplace_back();
    frames_.back().array = array;
  }
  void advance() {
    if (!frames_.empty() && frames_.back().array) ++frames_.back().index;
  }
  std::vector<Frame> frames_;
};

// nlohmann's message without its "[json.exception…] parse error at line…:" prefix and
// "syntax error while parsing value - " lead-in (we print our own position).
std::string syntax_detail(const std::string& what) {
  std::string s = what;
  if (auto p = s.find("column "); p != std::string::npos) {
    if (auto q = s.find(": ", p); q != std::string::npos) s = s.substr(q + 2);
  }
  if (s.rfind("syntax error ", 0) == 0) {
    if (auto q = s.find(" - "); q != std::string::npos) s = s.substr(q + 3);
  }
  // "last read" may quote invalid UTF-8 from the file: keep the message plain ASCII.
  for (char& c : s)
    if (static_cast<unsigned char>(c) >= 0x80) c = '?';
  if (s.size() > 200) s = s.substr(0, 200) + "...";
  return s;
}

// nlohmann reports the last character it read. For a well-formed token in the wrong place
// ("unexpected string literal") that is the token's end: point at its start instead.
std::size_t token_start(std::string_view text, std::size_t offset, const std::string& what) {
  if (offset >= text.size() || what.find("unexpected") == std::string::npos) return offset;
  auto word = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '+' || c == '-'; };
  if (text[offset] == '"') {
    for (std::size_t i = offset; i-- > 0;) {
      if (text[i] != '"') continue;
      std::size_t backslashes = 0;
      while (backslashes < i && text[i - 1 - backslashes] == '\\') ++backslashes;
      if (backslashes % 2 == 0) return i;
    }
    return offset;
  }
  while (offset > 0 && word(text[offset]) && word(text[offset - 1])) --offset;
  return offset;
}

}  // namespace

json parse_document(std::string_view text, const Source& source, int max_bracket_depth) {
  // The parser takes a NUL byte for the end of the input and would ignore what follows it.
  if (const std::size_t nul = text.find('\0'); nul != std::string_view::npos)
    fail_at(source, text, nul, "syntax error: a NUL byte (JSON text has none)");
  check_depth(text, source, max_bracket_depth);
  PointerTracker tracker;
  json::parser_callback_t callback = [&tracker](int, json::parse_event_t event, json& parsed) {
    return tracker.event(event, parsed);
  };
  try {
    return json::parse(text.begin(), text.end(), callback, /*allow_exceptions=*/true, /*ignore_comments=*/true);
  } catch (const json::parse_error& e) {
    // e.byte counts the characters read, the offending one included.
    const std::size_t last = e.byte == 0 ? 0 : e.byte - 1;
    fail_at(source, text, token_start(text, last, e.what()), "syntax error: " + syntax_detail(e.what()));
  } catch (const json::out_of_range& e) {  // e.g. 1e999: "number overflow parsing '1e999'"
    std::string what = e.what();
    if (auto p = what.find("] "); p != std::string::npos) what = what.substr(p + 2);
    fail_pointer(source, tracker.pointer(), "must be a finite number (" + what + ")");
  } catch (const PointerTracker::Duplicate& d) {
    fail_pointer(source, d.pointer, "duplicate key " + json(d.key).dump());
  }
}

std::string pointer_token(std::string_view key) {
  std::string out;
  for (char c : key) {
    if (c == '~') out += "~0";
    else if (c == '/') out += "~1";
    else out += c;
  }
  return out;
}

std::string format_number(double d) {
  std::ostringstream s;
  s << d;
  return s.str();
}

std::string describe(const json& v) {
  switch (v.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return v.get<bool>() ? "true" : "false";
    case json::value_t::number_float: {
      const double d = v.get<double>();
      if (std::isnan(d)) return "nan";
      if (std::isinf(d)) return d > 0 ? "inf" : "-inf";
      return v.dump();
    }
    case json::value_t::string: {
      std::string s = v.dump();
      return s.size() > 60 ? s.substr(0, 56) + "…\"" : s;
    }
    case json::value_t::array: {
      std::string s = v.dump();
      if (s.size() <= 60) return s;
      return "an array of " + std::to_string(v.size()) + " elements";
    }
    case json::value_t::object: return "an object";
    default: return v.dump();  // integers
  }
}

std::string quoted_list(const std::vector<std::string_view>& words) {
  std::string out;
  for (std::size_t i = 0; i < words.size(); ++i) out += (i ? ", \"" : "\"") + std::string(words[i]) + "\"";
  return out;
}

std::string_view closest(std::string_view word, const std::vector<std::string_view>& words) {
  auto lower = [](char c) { return static_cast<char>(c >= 'A' && c <= 'Z' ? c - 'A' + 'a' : c); };
  // Levenshtein distance, case-insensitive.
  auto distance = [&](std::string_view a, std::string_view b) {
    std::vector<std::size_t> row(b.size() + 1);
    for (std::size_t j = 0; j <= b.size(); ++j) row[j] = j;
    for (std::size_t i = 1; i <= a.size(); ++i) {
      std::size_t diagonal = row[0];
      row[0] = i;
      for (std::size_t j = 1; j <= b.size(); ++j) {
        const std::size_t up = row[j];
        row[j] = std::min({row[j] + 1, row[j - 1] + 1, diagonal + (lower(a[i - 1]) != lower(b[j - 1]))});
        diagonal = up;
      }
    }
    return row[b.size()];
  };
  std::string_view best;
  std::size_t best_distance = 3;  // suggest only close words
  for (std::string_view w : words) {
    const std::size_t d = distance(word, w);
    if (d < best_distance && d < std::max<std::size_t>(w.size(), 2)) best = w, best_distance = d;
  }
  return best;
}

std::string did_you_mean(std::string_view word, const std::vector<std::string_view>& words) {
  const std::string_view near = closest(word, words);
  return near.empty() ? "" : " (did you mean \"" + std::string(near) + "\"?)";
}

// ---- Value ----

void Value::fail(const std::string& message) const { fail_pointer(*source_, pointer_, message); }

double Value::number() const {
  if (!value_->is_number()) fail("must be a number, got " + describe(*value_));
  const double d = value_->get<double>();
  if (!std::isfinite(d)) fail("must be a finite number, got " + describe(*value_));
  return d;
}

double Value::positive() const {
  const bool ok = value_->is_number() && value_->get<double>() > 0 && std::isfinite(value_->get<double>());
  if (!ok) fail("must be a positive number, got " + describe(*value_));
  return value_->get<double>();
}

double Value::non_negative() const {
  const bool ok = value_->is_number() && value_->get<double>() >= 0 && std::isfinite(value_->get<double>());
  if (!ok) fail("must be a non-negative number, got " + describe(*value_));
  return value_->get<double>();
}

double Value::nonzero() const {
  const double d = number();
  if (d == 0) fail("must be non-zero, got " + describe(*value_));
  return d;
}

long long Value::integer(long long min, long long max) const {
  const std::string range = " from " + std::to_string(min) + " to " + std::to_string(max);
  if (value_->is_number_integer() && !value_->is_number_unsigned()) {
    const long long i = value_->get<long long>();
    if (i < min || i > max) fail("must be an integer" + range + ", got " + describe(*value_));
    return i;
  }
  if (value_->is_number_unsigned()) {
    const unsigned long long u = value_->get<unsigned long long>();
    if (max < 0 || u > static_cast<unsigned long long>(max) || static_cast<long long>(u) < min)
      fail("must be an integer" + range + ", got " + describe(*value_));
    return static_cast<long long>(u);
  }
  // 1e3 or 8.0 are integers written as floats: accept them when integral and in range.
  if (value_->is_number_float()) {
    const double d = value_->get<double>();
    if (!std::isfinite(d) || d != std::floor(d)) fail("must be an integer, got " + describe(*value_));
    if (d < static_cast<double>(min) || d > static_cast<double>(max))
      fail("must be an integer" + range + ", got " + describe(*value_));
    return static_cast<long long>(d);
  }
  fail("must be an integer, got " + describe(*value_));
}

bool Value::boolean() const {
  if (!value_->is_boolean()) fail("must be true or false, got " + describe(*value_));
  return value_->get<bool>();
}

const std::string& Value::string() const {
  if (!value_->is_string()) fail("must be a string, got " + describe(*value_));
  return value_->get_ref<const std::string&>();
}

Vec3 Value::vec3() const {
  if (!value_->is_array() || value_->size() != 3) fail("must be an array of 3 numbers [x, y, z], got " + describe(*value_));
  return {element(0).number(), element(1).number(), element(2).number()};
}

Vec3 Value::direction() const {
  const Vec3 v = vec3();
  const double n = v.stableNorm();  // a plain norm overflows to inf for components above 1e154
  if (!(n > 1e-12) || !std::isfinite(n))
    fail("must be a non-zero vector (of length at least 1e-12), got " + describe(*value_));
  return v / n;
}

Vec2 Value::vec2() const {
  if (!value_->is_array() || value_->size() != 2) fail("must be an array of 2 numbers, got " + describe(*value_));
  return {element(0).number(), element(1).number()};
}

Color Value::color() const {
  const std::string* s = value_->is_string() ? &value_->get_ref<const std::string&>() : nullptr;
  const bool ok = s && s->size() == 7 && (*s)[0] == '#' &&
                  std::all_of(s->begin() + 1, s->end(), [](char c) { return std::isxdigit(static_cast<unsigned char>(c)); });
  if (!ok) fail("must be a color \"#rrggbb\", got " + describe(*value_));
  auto channel = [&](int i) { return static_cast<float>(std::stoi(s->substr(1 + 2 * i, 2), nullptr, 16)) / 255.0f; };
  return {channel(0), channel(1), channel(2)};
}

const std::string& Value::checked_choice(const std::vector<std::string_view>& names) const {
  if (value_->is_string()) {
    const std::string& s = value_->get_ref<const std::string&>();
    if (std::find(names.begin(), names.end(), s) != names.end()) return s;
    std::string message = "must be one of " + quoted_list(names) + ", got " + describe(*value_);
    fail(message + did_you_mean(s, names));
  }
  fail("must be one of " + quoted_list(names) + ", got " + describe(*value_));
}

std::vector<Value> Value::elements(std::size_t min_count) const {
  if (!value_->is_array()) fail("must be an array, got " + describe(*value_));
  if (value_->size() < min_count)
    fail("must have at least " + std::to_string(min_count) + (min_count == 1 ? " element" : " elements") + ", got " +
         std::to_string(value_->size()));
  std::vector<Value> out;
  out.reserve(value_->size());
  for (std::size_t i = 0; i < value_->size(); ++i) out.push_back(element(i));
  return out;
}

Value Value::element(std::size_t index) const {
  return Value(*source_, (*value_)[index], pointer_ + "/" + std::to_string(index));
}

Object Value::object(std::vector<std::string_view> allowed) const { return Object(*this, std::move(allowed)); }

// ---- Object ----

Object::Object(const Value& value, std::vector<std::string_view> allowed) : value_(value) {
  if (!value.is_object()) value.fail("must be an object, got " + describe(value.raw()));
  for (const auto& [key, item] : value.raw().items()) {
    if (std::find(allowed.begin(), allowed.end(), key) != allowed.end()) continue;
    const std::string near = did_you_mean(key, allowed);
    std::string message = "unknown key" + near;
    if (near.empty() && !allowed.empty())
      message += " (allowed here: " + quoted_list(allowed) + ")";
    fail_pointer(value.source(), value.pointer() + "/" + pointer_token(key), message);
  }
}

bool Object::has(std::string_view key) const { return value_.raw().contains(key); }

std::optional<Value> Object::find(std::string_view key) const {
  auto it = value_.raw().find(key);
  if (it == value_.raw().end()) return std::nullopt;
  return Value(value_.source(), *it, value_.pointer() + "/" + pointer_token(key));
}

Value Object::required(std::string_view key) const {
  if (auto v = find(key)) return *v;
  fail("missing required key \"" + std::string(key) + "\"");
}

std::vector<std::string_view> Object::present(const std::vector<std::string_view>& keys) const {
  std::vector<std::string_view> out;
  for (std::string_view k : keys)
    if (has(k)) out.push_back(k);
  return out;
}

void Object::exclusive(std::string_view key, const std::vector<std::string_view>& others) const {
  if (!has(key)) return;
  for (std::string_view other : others)
    if (other != key && has(other))
      find(key)->fail("\"" + std::string(key) + "\" cannot be combined with \"" + std::string(other) + "\"");
}

}  // namespace blobtex::scene_detail
