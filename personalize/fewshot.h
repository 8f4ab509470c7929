// Few-shot learners over DDFP vectors (auxft.md §4.3). Support vectors come
// with their coarse class (the detector's class set) and their fine label
// (the personal instance); a query comes with the coarse class the detector
// predicted and gets a fine label, or kNoFine (the detection is dropped).
//
// Distances on float32 vectors of length D, as the reference:
//   cos(q, p) = 1 - q.p / max(|q| |p|, 1e-8)
//   l1(q, p)  = mean_d |q_d - p_d|            (F.l1_loss, mean reduction)
//   l2(q, p)  = mean_d (q_d - p_d)^2          (F.mse_loss: squared, / D)
//
// Conditional (the paper's learner): prototypes[coarse][fine] as running
// means p <- (p n + f)/(n + 1), keys in insertion order; with consider_coarse
// each coarse set starts with a fallback entry (the running centroid of all
// its vectors). A query of coarse class c: unknown c -> kNoFine; else over the
// candidates K of c, prob = mean_m softmax_k(1/(d_m(f, p_k) + 1e-5)) for the
// configured distances m (cos, l1, l2 by default), winner = argmax (first on
// ties); the fallback winning -> kNoFine.
//
// Flat protonets (not conditioned on the coarse class): nearest prototype of
// all, by the chosen distance (argmax of 1/(d + 1e-5) = argmin d, first on
// ties). Protonet-l2 = the reference's BaseProtonet; Protonet-cos the paper's
// row the code lacks; SimpleShot = Protonet-l2 on L2-normalised vectors
// (support and query). With consider_coarse they hold one fallback centroid
// per coarse class in their own key space (the reference's "-c" keys collide
// with fine id 0 for c = 0, §8.7: fixed).
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

namespace auxft::personalize {

constexpr int kNoFine = -1;

enum class Distance { cos, l1, l2 };
float distance(Distance d, const float* q, const float* p, int64_t D);
Distance parse_distance(const std::string& s);  // "cos", "l1", "l2"

struct Prototype {
  int coarse = 0;
  int fine = kNoFine;  // kNoFine: a coarse fallback centroid
  int64_t count = 0;
  std::vector<float> mean;
};

class FewShotLearner {
 public:
  virtual ~FewShotLearner() = default;
  virtual std::string name() const = 0;
  // Forgets every prototype (a new episode).
  virtual void reset() = 0;
  // One support vector. Throws std::invalid_argument on a dimension change
  // or a negative fine label.
  virtual void add(const std::vector<float>& f, int coarse, int fine) = 0;
  // Fine label for a query of predicted coarse class `coarse`, or kNoFine.
  virtual int classify(const std::vector<float>& f, int coarse) const = 0;
  // Every prototype, fallbacks included, in insertion order.
  virtual std::vector<Prototype> prototypes() const = 0;
  // Restores prototypes (e.g. from a store): same as adding them in order
  // with their counts.
  virtual void load(const std::vector<Prototype>& protos) = 0;
};

// Running-mean update p <- (p n + f)/(n + 1), n <- n + 1 (float32, as torch).
void running_mean_update(Prototype& p, const std::vector<float>& f);

class ConditionalLearner : public FewShotLearner {
 public:
  explicit ConditionalLearner(bool consider_coarse = false,
                              std::vector<Distance> distances = {Distance::cos, Distance::l1, Distance::l2});
  std::string name() const override { return "conditional"; }
  void reset() override { sets_.clear(); dim_ = -1; }
  void add(const std::vector<float>& f, int coarse, int fine) override;
  int classify(const std::vector<float>& f, int coarse) const override;
  std::vector<Prototype> prototypes() const override;
  void load(const std::vector<Prototype>& protos) override;
  // prob over the candidates of `coarse` (empty when unknown), in prototypes() order.
  std::vector<float> probabilities(const std::vector<float>& f, int coarse) const;

 private:
  struct CoarseSet {
    int coarse;
    std::vector<Prototype> entries;  // the fallback first when consider_coarse
  };
  const CoarseSet* find(int coarse) const;
  bool consider_coarse_;
  std::vector<Distance> distances_;
  std::vector<CoarseSet> sets_;
  int64_t dim_ = -1;
};

class FlatProtonet : public FewShotLearner {
 public:
  FlatProtonet(std::string name, Distance d, bool normalise, bool consider_coarse = false);
  std::string name() const override { return name_; }
  void reset() override { protos_.clear(); dim_ = -1; }
  void add(const std::vector<float>& f, int coarse, int fine) override;
  int classify(const std::vector<float>& f, int coarse) const override;
  std::vector<Prototype> prototypes() const override { return protos_; }
  void load(const std::vector<Prototype>& protos) override;

 private:
  Prototype& entry(int coarse, int fine);
  std::string name_;
  Distance dist_;
  bool normalise_, consider_coarse_;
  std::vector<Prototype> protos_;  // fine ones and (coarse, kNoFine) fallbacks, insertion order
  int64_t dim_ = -1;
};

// "conditional", "protonet-cos", "protonet-l2", "simpleshot".
std::unique_ptr<FewShotLearner> make_learner(const std::string& name, bool consider_coarse);
std::vector<std::string> learner_names();

}  // namespace auxft::personalize
