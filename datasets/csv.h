// A streaming CSV reader (RFC 4180: comma separated, fields optionally in
// double quotes, "" inside quotes is a quote, a quoted field may span lines).
// It reads one record at a time from a file, so a multi-GB OpenImages
// annotation file is never held in memory, and it knows the line number each
// record starts on and how many bytes it has consumed (for progress/ETA).
#pragma once

#include <cstdint>
#include <fstream>
#include <string>
#include <vector>

namespace auxft::datasets {

// Bounds checked while reading, so a hostile or corrupt file (a 2 GB line
// without a newline, a million-field row) is refused with "file:line: ...
// (limit N)" before it can take the memory. The defaults are far above any
// real OpenImages file (lines < 1 KiB, 8-13 fields, ~15M box rows).
struct CsvLimits {
  int64_t max_line_bytes = 1 << 20;    // one physical line
  int64_t max_field_bytes = 64 << 10;  // one field (a quoted one may span lines)
  int64_t max_fields = 4096;           // fields in one record
  int64_t max_records = 500'000'000;   // records in the file (header included)
};

class CsvReader {
 public:
  // Throws DataError naming the file if it cannot be opened.
  explicit CsvReader(const std::string& path, const CsvLimits& limits = {});

  // Reads the next record into fields (an empty line is skipped). Returns
  // false at the end of the file. Throws DataError "file:line: ..." on an
  // unterminated quoted field or a record over a CsvLimits bound.
  bool next(std::vector<std::string>& fields);

  // 1-based line on which the last record returned by next() starts.
  int64_t line() const { return record_line_; }
  int64_t bytes_read() const { return bytes_read_; }
  int64_t file_size() const { return file_size_; }
  const std::string& path() const { return path_; }

  // Index of a column in a header row, or -1.
  static int find_column(const std::vector<std::string>& header, const std::string& name);

 private:
  bool read_line(std::string& line);
  void add_char(std::string& field, char c, size_t field_index) const;
  void end_field(std::vector<std::string>& fields, std::string& field) const;

  std::string path_;
  CsvLimits limits_;
  std::vector<char> buffer_, line_buffer_;
  int64_t records_ = 0;
  std::ifstream in_;
  std::string line_;
  int64_t line_no_ = 0, record_line_ = 0, bytes_read_ = 0, file_size_ = 0;
};

}  // namespace auxft::datasets
