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

class CsvReader {
 public:
  // Throws DataError naming the file if it cannot be opened.
  explicit CsvReader(const std::string& path);

  // Reads the next record into fields (an empty line is skipped). Returns
  // false at the end of the file. Throws DataError "file:line: ..." on an
  // unterminated quoted field.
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

  std::string path_;
  std::vector<char> buffer_;
  std::ifstream in_;
  std::string line_;
  int64_t line_no_ = 0, record_line_ = 0, bytes_read_ = 0, file_size_ = 0;
};

}  // namespace auxft::datasets
