// SPDX-License-Identifier: GPL-3.0-or-later
#pragma once
/// Internal helpers shared by the readers (not part of the public io interface): loading a file with
/// the standard checks, number parsing without locale or exceptions, and building a cloud that drops
/// non-finite points and counts them.
#include <cstddef>
#include <cstdint>
#include <ostream>
#include <string>
#include <string_view>
#include <vector>

#include "geometry/io/cloud_io.hpp"

namespace slidemap::io::detail {

/// The longest text line any reader accepts (1 MiB): a longer one is an error naming the file and the
/// line, so a file without line breaks (a device, a binary file named .xyz) is refused after reading
/// that much of it, not after loading all of it.
inline constexpr std::size_t kMaxLineBytes = std::size_t(1) << 20;

/// Throws Error(path, ...) unless `path` names a regular file (symlinks followed): "no such file", "is
/// a directory", "is a FIFO", "is a character device" ... Uses stat(), which never blocks, so it is
/// called before open() (opening a FIFO blocks until a writer comes).
void require_regular_file(const std::string& path);

/// A regular file mapped read-only: its pages are read when first touched, so a reader that checks its
/// header against the file size before looking at the body costs the header's pages only, whatever the
/// body holds or claims. Throws Error(path, ...) when the file is not a regular file, unreadable or
/// empty. (A file truncated by another process while mapped raises SIGBUS: readers assume their
/// input is not being rewritten.)
class MappedFile {
 public:
  explicit MappedFile(const std::string& path);
  ~MappedFile();
  MappedFile(const MappedFile&) = delete;
  MappedFile& operator=(const MappedFile&) = delete;
  std::string_view bytes() const { return {static_cast<const char*>(data_), size_}; }
  operator std::string_view() const { return bytes(); }

 private:
  void* data_ = nullptr;
  std::size_t size_ = 0;
};

/// The whole file copied into a string (for callers that keep the text). The same checks as
/// MappedFile; refuses files over `max_bytes`.
std::string read_file_bytes(const std::string& path, std::size_t max_bytes = std::size_t(1) << 30);

/// True for a 3DTK scanner resolution line, `W x H` with optional blanks around each part and `x` or
/// `X` (e.g. "361 x 401"). Linear in the line's length and without recursion, unlike std::regex.
bool is_resolution_line(std::string_view line);

/// Parses a whole token as a number ("nan", "inf", a leading '+' accepted). False if not a number,
/// and for tokens over 4 KiB (no number needs that many digits).
bool parse_double(std::string_view token, double& value);
/// Parses a whole token as a non-negative integer. False if not one (or it overflows).
bool parse_size(std::string_view token, std::size_t& value);

/// Splits on spaces and tabs (and commas when `commas`), dropping empty tokens.
std::vector<std::string_view> split_tokens(std::string_view line, bool commas = false);

/// Iterates lines of a buffer, stripping a trailing '\r'; line numbers start at 1. A line longer than
/// kMaxLineBytes throws Error(name, "line N: longer than 1 MiB ...") once that much has been scanned.
class LineReader {
 public:
  explicit LineReader(std::string_view data, std::string name, std::size_t first_line = 1)
      : data_(data), name_(std::move(name)), line_no_(first_line - 1) {}
  bool next(std::string_view& line);
  std::size_t line_number() const { return line_no_; }
  std::size_t offset() const { return pos_; }  ///< byte offset just after the last line read

 private:
  std::string_view data_;
  std::string name_;
  std::size_t pos_ = 0;
  std::size_t line_no_;
};

/// a * b, false on overflow.
inline bool checked_mul(std::size_t a, std::size_t b, std::size_t& r) { return !__builtin_mul_overflow(a, b, &r); }
inline bool checked_add(std::size_t a, std::size_t b, std::size_t& r) { return !__builtin_add_overflow(a, b, &r); }

/// Reads a little- or big-endian scalar of `size` bytes and kind 'F' (float), 'I' (signed) or 'U'.
/// The caller has validated (kind, size) and that `size` bytes are readable.
double read_scalar(const std::uint8_t* p, char kind, std::size_t size, bool big_endian);

/// Collects points, dropping (and counting) those with a coordinate that is not finite as float.
class CloudBuilder {
 public:
  CloudBuilder(bool with_intensity, std::size_t reserve_hint);
  void add(double x, double y, double z, double intensity = 0.0);
  /// Moves the cloud into `out`; throws Error(name, "no finite points") when none was kept.
  void finish(LoadedCloud& out, const std::string& name);

 private:
  PointCloud cloud_;
  bool with_intensity_;
  std::size_t dropped_ = 0;
};

std::string quoted(std::string_view s);  ///< 'text', shortened to 40 characters, for messages

/// Writes one line per point, "x y z[ intensity]", each float in its shortest round-trip form (the
/// ascii body of both the PCD and the PLY writer).
void write_ascii_rows(std::ostream& out, const PointCloud& cloud);

}  // namespace slidemap::io::detail
