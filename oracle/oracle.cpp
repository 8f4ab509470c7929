// make_oracle and the DINOv2 oracles (see oracle/oracle.h, docs/oracle.md).
#include "oracle/oracle.h"

#include <stdexcept>

#include "core/autograd/grad_mode.h"
#include "core/ops/ops.h"
#include "nn/dinov2.h"
#include "oracle/oracle_builtin.h"
#include "util/sha256.h"

namespace auxft::oracle {

using nn::DinoV2;
using nn::DinoV2Features;
using nn::load_dinov2_weights;

namespace {

class DinoV2Oracle : public Oracle {
 public:
  DinoV2Oracle(std::string name, const std::string& weights, bool eval_features) : eval_(eval_features) {
    model_ = std::make_shared<DinoV2>();
    load_dinov2_weights(*model_, weights);
    info_.name = std::move(name);
    info_.weights_hash = "sha256:" + util::sha256_file(weights);
    info_.channels = model_->config().embed_dim;
    info_.patch = model_->config().patch;
    info_.normalisation = eval_ ? "unit" : "imagenet";
    info_.output = eval_ ? "x_norm_patchtokens" : "x_prenorm_patchtokens";
  }
  const OracleInfo& info() const override { return info_; }

  Tensor compute(const Tensor& images) override {
    check_oracle_input(info_, images);
    NoGradGuard no_grad;
    Tensor x = images;
    if (!eval_) {  // torchvision Normalize(mean, std) on x/255 (auxft.md §1.3)
      const Tensor mean = Tensor::from_vector({0.485, 0.456, 0.406}, {1, 3, 1, 1});
      const Tensor stdv = Tensor::from_vector({0.229, 0.224, 0.225}, {1, 3, 1, 1});
      x = div(sub(images, mean), stdv);
    }
    const DinoV2Features f = model_->forward_features(x, eval_);
    return eval_ ? f.norm : f.prenorm;
  }

 private:
  bool eval_;
  std::shared_ptr<DinoV2> model_;
  OracleInfo info_;
};

}  // namespace

std::vector<std::string> oracle_names() { return {"dinov2-vits14", "dinov2-vits14-eval", "builtin"}; }

std::unique_ptr<Oracle> make_oracle(const std::string& name, const std::string& weights) {
  if (name == "builtin") return std::make_unique<BuiltinOracle>();
  if (name == "dinov2-vits14" || name == "dinov2-vits14-eval") {
    if (weights.empty())
      throw std::invalid_argument("oracle " + name +
                                  ": needs --weights W.safetensors (the official checkpoint converted with "
                                  "scripts/convert_dinov2.py, or a Hugging Face facebook/dinov2-small "
                                  "model.safetensors); --oracle builtin needs none");
    return std::make_unique<DinoV2Oracle>(name, weights, name == "dinov2-vits14-eval");
  }
  std::string choices;
  for (const auto& n : oracle_names()) choices += (choices.empty() ? "" : ", ") + n;
  throw std::invalid_argument("unknown oracle '" + name + "' (choices: " + choices + ")");
}

void check_oracle_input(const OracleInfo& info, const Tensor& images) {
  const std::string what = "oracle " + info.name + ": ";
  if (!images.defined() || images.dim() != 4 || images.size(1) != 3 || images.dtype() != DType::f32)
    throw std::invalid_argument(what + "expected a float32 (B,3,H,W) RGB batch in [0,1]; got " +
                                (images.defined() ? std::string(dtype_name(images.dtype())) + " " +
                                                        shape_str(images.shape())
                                                  : std::string("undefined")));
  const int64_t p = info.patch;
  if (images.size(2) <= 0 || images.size(3) <= 0 || images.size(2) % p != 0 || images.size(3) % p != 0)
    throw std::invalid_argument(what + "H and W must be positive multiples of " + std::to_string(p) + "; got " +
                                shape_str(images.shape()));
}

}  // namespace auxft::oracle
