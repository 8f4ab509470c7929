// A quick integrity check of an image file before it enters a dataset: it
// exists, is not empty, has an image signature OpenCV can decode, and a JPEG
// or PNG is not truncated. libjpeg decodes a truncated JPEG without an error
// (it pads the missing rows with grey and prints "Premature end of JPEG
// file"), so the end-of-image marker is checked explicitly, as ultralytics'
// verify_image_label does.
#pragma once

#include <string>

namespace auxft::data {

// Empty string if the file looks complete and decodable, else the reason
// ("truncated JPEG (no end-of-image marker)", "cannot decode", ...).
// full_decode: also decode the pixels (slower, catches corrupt payloads).
std::string check_image_file(const std::string& path, bool full_decode = false);

}  // namespace auxft::data
