// The ONNX detector (see detector_onnx.h).
#include "export/detector_onnx.h"

#include <cstring>
#include <opencv2/dnn.hpp>
#include <regex>
#include <stdexcept>

#include "export/onnx_reader.h"
#include "export/onnx_writer.h"
#include "nn/checkpoint_meta.h"

namespace auxft::exporting {

struct OnnxDetector::Impl {
  cv::dnn::Net net;
  int64_t in_h = 0, in_w = 0;
  bool has_r1 = false, has_feats = false;
  int64_t params = 0, translator_params = 0;
};

namespace {

// ultralytics writes names as a Python dict: "{0: 'person', 1: 'bicycle'}".
std::vector<std::string> ultralytics_names(const std::string& dict, int64_t nc) {
  std::vector<std::string> names;
  static const std::regex entry(R"((\d+)\s*:\s*'([^']*)')");
  for (auto it = std::sregex_iterator(dict.begin(), dict.end(), entry); it != std::sregex_iterator(); ++it) {
    const int64_t i = std::stoll((*it)[1].str());
    if (i < 0 || i >= nc) continue;
    if (static_cast<int64_t>(names.size()) <= i) names.resize(static_cast<size_t>(i + 1));
    names[static_cast<size_t>(i)] = (*it)[2].str();
  }
  for (size_t i = 0; i < names.size(); ++i)
    if (names[i].empty()) names[i] = "class" + std::to_string(i);
  return names;
}

// Names, arch, translator and resample from metadata_props: ours are the
// checkpoint metadata (checked by CheckpointMeta::from_map); others best effort.
void read_metadata(DetectorInfo& info, const OnnxFileInfo& f, const std::string& path) {
  info.metadata = f.metadata;
  if (f.metadata.count(nn::ckpt::kFormat)) {
    const nn::CheckpointMeta meta = nn::CheckpointMeta::from_map(f.metadata, path + ": metadata_props");
    if (meta.nc != 0 && meta.nc != info.nc)
      throw std::runtime_error(path + ": metadata_props nc " + std::to_string(meta.nc) + " but output0 has " +
                               std::to_string(info.nc) + " classes");
    if (meta.scale) info.arch = meta.arch();
    info.names = meta.names;
    if (!meta.translator.empty()) info.translator_variant = meta.translator;
  } else if (f.metadata.count("names")) {
    info.names = ultralytics_names(f.metadata.at("names"), info.nc);
    info.arch = "onnx";
  } else {
    info.arch = "onnx";
  }
  fill_class_names(info.names, info.nc);
}

const OnnxValue& required_value(const OnnxValue* v, const std::string& path, const char* what, size_t dims) {
  if (!v) throw std::runtime_error(path + ": an ONNX model without " + what);
  if (v->shape.size() != dims)
    throw std::runtime_error(path + ": " + what + " has shape " + shape_str(v->shape) + ", expected " +
                             std::to_string(dims) + " static dimensions");
  for (int64_t d : v->shape)
    if (d <= 0) throw std::runtime_error(path + ": " + what + " " + shape_str(v->shape) + " is not static");
  return *v;
}

// Parameters: the float initializers of the convolutions (ours are named
// "<module>_<n>.weight|bias"), the Translator's being the "fmap*" ones.
void count_parameters(OnnxDetector::Impl& m, const OnnxFileInfo& f) {
  auto ends_with = [](const std::string& s, const std::string& tail) {
    return s.size() >= tail.size() && s.compare(s.size() - tail.size(), tail.size(), tail) == 0;
  };
  for (const OnnxInitializer& init : f.initializers) {
    if (!ends_with(init.name, ".weight") && !ends_with(init.name, ".bias")) continue;
    m.params += init.numel;
    if (init.name.rfind("fmap", 0) == 0) m.translator_params += init.numel;
  }
}

Tensor to_tensor(const cv::Mat& m) {
  Shape shape;
  for (int d = 0; d < m.dims; ++d) shape.push_back(m.size[d]);
  Tensor t = Tensor::empty(shape);
  const cv::Mat c = m.isContinuous() ? m : m.clone();
  std::memcpy(t.data<float>(), c.ptr<float>(), static_cast<size_t>(t.numel()) * sizeof(float));
  return t;
}

}  // namespace

std::unique_ptr<OnnxDetector> OnnxDetector::load(const std::string& path) {
  const OnnxFileInfo f = read_onnx_info(path);
  if (f.inputs.size() != 1) throw std::runtime_error(path + ": an ONNX model with " + std::to_string(f.inputs.size()) + " inputs, expected one (images)");
  const OnnxValue& in = required_value(&f.inputs[0], path, "a static [1, 3, H, W] input", 4);
  const OnnxValue& y = required_value(f.output("output0"), path, "output0 [1, 4 + nc, A]", 3);
  if (in.shape[0] != 1 || in.shape[1] != 3 || y.shape[0] != 1 || y.shape[1] <= 4)
    throw std::runtime_error(path + ": input " + shape_str(in.shape) + " / output0 " + shape_str(y.shape) +
                             ": expected [1, 3, H, W] -> [1, 4 + nc, A]");
  auto impl = std::make_unique<Impl>();
  impl->in_h = in.shape[2];
  impl->in_w = in.shape[3];
  DetectorInfo info;
  info.path = path;
  info.file_kind = "an ONNX model";
  info.nc = y.shape[1] - 4;
  info.imgsz = impl->in_h;
  info.fixed_input = true;
  read_metadata(info, f, path);
  if (const OnnxValue* r1 = f.output("r1"); r1 && r1->shape.size() == 4 && r1->shape[2] > 0) {
    impl->has_r1 = true;
    info.r1_channels = r1->shape[1];
    info.oracle_patch = impl->in_h / r1->shape[2];
  }
  impl->has_feats = true;
  for (int i = 0; i < 3; ++i) {
    const OnnxValue* p = f.output(kOnnxFeatureOutputs[i]);
    if (!p || p->shape.size() != 4) impl->has_feats = false;
    else info.feature_channels[static_cast<size_t>(i)] = p->shape[1];
  }
  if (!impl->has_feats) info.feature_channels = {0, 0, 0};
  count_parameters(*impl, f);
  try {
    impl->net = cv::dnn::readNetFromONNX(path);
  } catch (const cv::Exception& e) {
    throw std::runtime_error(path + ": OpenCV DNN cannot read this ONNX graph: " + e.msg);
  }
  if (impl->net.empty()) throw std::runtime_error(path + ": OpenCV DNN read an empty network");
  return std::unique_ptr<OnnxDetector>(new OnnxDetector(std::move(info), std::move(impl)));
}

OnnxDetector::OnnxDetector(DetectorInfo info, std::unique_ptr<Impl> impl)
    : Detector(std::move(info)), impl_(std::move(impl)) {}

OnnxDetector::~OnnxDetector() = default;

DetectorOutput OnnxDetector::forward(const Tensor& x, bool with_r1) {
  if (x.dim() != 4 || x.size(0) != 1 || x.size(1) != 3 || x.size(2) != impl_->in_h || x.size(3) != impl_->in_w)
    throw std::invalid_argument(path() + ": an ONNX model of fixed input [1, 3, " + std::to_string(impl_->in_h) + ", " +
                                std::to_string(impl_->in_w) + "], got " + shape_str(x.shape()) +
                                " (export it again with that --imgsz)");
  const Tensor c = x.dtype() == DType::f32 && x.is_contiguous() ? x : x.to(DType::f32).contiguous_copy();
  const int dims[4] = {1, 3, static_cast<int>(impl_->in_h), static_cast<int>(impl_->in_w)};
  // OpenCV copies the blob into its own input buffer; the data is only read.
  const cv::Mat blob(4, dims, CV_32F, const_cast<float*>(c.data<float>()));
  impl_->net.setInput(blob, "images");
  std::vector<cv::String> names{"output0"};
  const bool r1 = with_r1 && impl_->has_r1;
  if (r1) names.emplace_back("r1");
  if (impl_->has_feats)
    for (const char* p : kOnnxFeatureOutputs) names.emplace_back(p);
  std::vector<cv::Mat> outs;
  impl_->net.forward(outs, names);
  DetectorOutput out;
  size_t k = 0;
  out.y = to_tensor(outs[k++]);
  if (r1) out.r1 = to_tensor(outs[k++]);
  while (k < outs.size()) out.feats.push_back(to_tensor(outs[k++]));
  return out;
}

int64_t OnnxDetector::num_parameters(bool with_translator) const {
  return with_translator ? impl_->params : impl_->params - impl_->translator_params;
}

}  // namespace auxft::exporting
