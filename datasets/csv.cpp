#include "datasets/csv.h"

#include <filesystem>

#include "data/files.h"

namespace auxft::datasets {

using data::data_error;

CsvReader::CsvReader(const std::string& path) : path_(path) {
  // A 1 MiB read buffer (set before open, as libstdc++ requires): the train
  // annotation file is ~2.3 GB.
  buffer_.resize(1 << 20);
  in_.rdbuf()->pubsetbuf(buffer_.data(), static_cast<std::streamsize>(buffer_.size()));
  in_.open(path, std::ios::binary);
  if (!in_) data_error(path, 0, "cannot open CSV file");
  std::error_code ec;
  file_size_ = static_cast<int64_t>(std::filesystem::file_size(path, ec));
  if (ec) file_size_ = 0;
}

bool CsvReader::read_line(std::string& line) {
  if (!std::getline(in_, line)) return false;
  ++line_no_;
  bytes_read_ += static_cast<int64_t>(line.size()) + 1;
  if (!line.empty() && line.back() == '\r') line.pop_back();  // CRLF files
  // A UTF-8 byte-order mark at the very start (Excel exports) is not data.
  if (line_no_ == 1 && line.size() >= 3 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
  return true;
}

bool CsvReader::next(std::vector<std::string>& fields) {
  fields.clear();
  do {
    if (!read_line(line_)) return false;
  } while (line_.empty());
  record_line_ = line_no_;

  std::string field;
  bool in_quotes = false;
  size_t i = 0;
  for (;;) {
    if (i == line_.size()) {
      if (!in_quotes) break;
      // A quoted field continues on the next physical line.
      field.push_back('\n');
      if (!read_line(line_))
        data_error(path_, record_line_, "unterminated quoted field at end of file");
      i = 0;
      continue;
    }
    const char c = line_[i++];
    if (in_quotes) {
      if (c == '"') {
        if (i < line_.size() && line_[i] == '"') {
          field.push_back('"');
          ++i;
        } else {
          in_quotes = false;
        }
      } else {
        field.push_back(c);
      }
    } else if (c == ',') {
      fields.push_back(std::move(field));
      field.clear();
    } else if (c == '"' && field.empty()) {
      in_quotes = true;
    } else {
      field.push_back(c);
    }
  }
  fields.push_back(std::move(field));
  return true;
}

int CsvReader::find_column(const std::vector<std::string>& header, const std::string& name) {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

}  // namespace auxft::datasets
