#include "datasets/csv.h"

#include <filesystem>

#include "data/files.h"

namespace auxft::datasets {

using data::data_error;

CsvReader::CsvReader(const std::string& path, const CsvLimits& limits) : path_(path), limits_(limits) {
  // A 1 MiB read buffer (set before open, as libstdc++ requires): the train
  // annotation file is ~2.3 GB.
  buffer_.resize(1 << 20);
  in_.rdbuf()->pubsetbuf(buffer_.data(), static_cast<std::streamsize>(buffer_.size()));
  in_.open(path, std::ios::binary);
  if (!in_) data_error(path, 0, "cannot open CSV file");
  std::error_code ec;
  file_size_ = static_cast<int64_t>(std::filesystem::file_size(path, ec));
  if (ec) file_size_ = 0;
  // One byte for the terminating NUL, one to tell "exactly at the limit" from "over".
  line_buffer_.resize(static_cast<size_t>(limits_.max_line_bytes) + 2);
}

// One physical line, read into a fixed buffer: a line over the limit stops
// the read there instead of growing a string to the size of the file.
bool CsvReader::read_line(std::string& line) {
  in_.getline(line_buffer_.data(), static_cast<std::streamsize>(line_buffer_.size()));
  const auto got = static_cast<int64_t>(in_.gcount());
  if (in_.fail()) {
    if (got == 0) {
      if (in_.bad()) data_error(path_, line_no_, "read error");
      return false;  // end of file
    }
    data_error(path_, line_no_ + 1,
               "line longer than " + std::to_string(limits_.max_line_bytes) + " bytes (limit max_line_bytes)");
  }
  const bool had_newline = !in_.eof();
  const int64_t len = got - (had_newline ? 1 : 0);
  if (len > limits_.max_line_bytes)
    data_error(path_, line_no_ + 1,
               "line longer than " + std::to_string(limits_.max_line_bytes) + " bytes (limit max_line_bytes)");
  line.assign(line_buffer_.data(), static_cast<size_t>(len));
  ++line_no_;
  bytes_read_ += len + 1;  // a missing final newline counted as if present, as before
  if (!line.empty() && line.back() == '\r') line.pop_back();  // CRLF files
  // A UTF-8 byte-order mark at the very start (Excel exports) is not data.
  if (line_no_ == 1 && line.size() >= 3 && line.compare(0, 3, "\xEF\xBB\xBF") == 0) line.erase(0, 3);
  return true;
}

void CsvReader::add_char(std::string& field, char c, size_t field_index) const {
  if (static_cast<int64_t>(field.size()) >= limits_.max_field_bytes)
    data_error(path_, record_line_,
               "field " + std::to_string(field_index + 1) + " longer than " + std::to_string(limits_.max_field_bytes) +
                   " bytes (limit max_field_bytes)");
  field.push_back(c);
}

void CsvReader::end_field(std::vector<std::string>& fields, std::string& field) const {
  if (static_cast<int64_t>(fields.size()) >= limits_.max_fields)
    data_error(path_, record_line_,
               "more than " + std::to_string(limits_.max_fields) + " fields in one record (limit max_fields)");
  fields.push_back(std::move(field));
  field.clear();
}

bool CsvReader::next(std::vector<std::string>& fields) {
  fields.clear();
  do {
    if (!read_line(line_)) return false;
  } while (line_.empty());
  record_line_ = line_no_;
  if (++records_ > limits_.max_records)
    data_error(path_, record_line_,
               "more than " + std::to_string(limits_.max_records) + " records (limit max_records)");

  std::string field;
  bool in_quotes = false;
  size_t i = 0;
  for (;;) {
    if (i == line_.size()) {
      if (!in_quotes) break;
      // A quoted field continues on the next physical line.
      add_char(field, '\n', fields.size());
      if (!read_line(line_))
        data_error(path_, record_line_, "unterminated quoted field at end of file");
      i = 0;
      continue;
    }
    const char c = line_[i++];
    if (in_quotes) {
      if (c == '"') {
        if (i < line_.size() && line_[i] == '"') {
          add_char(field, '"', fields.size());
          ++i;
        } else {
          in_quotes = false;
        }
      } else {
        add_char(field, c, fields.size());
      }
    } else if (c == ',') {
      end_field(fields, field);
    } else if (c == '"' && field.empty()) {
      in_quotes = true;
    } else {
      add_char(field, c, fields.size());
    }
  }
  end_field(fields, field);
  return true;
}

int CsvReader::find_column(const std::vector<std::string>& header, const std::string& name) {
  for (size_t i = 0; i < header.size(); ++i)
    if (header[i] == name) return static_cast<int>(i);
  return -1;
}

}  // namespace auxft::datasets
