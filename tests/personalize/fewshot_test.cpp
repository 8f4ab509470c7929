// Few-shot learners on hand-built vectors whose correct labels are known.
#include "personalize/fewshot.h"

#include <gtest/gtest.h>

#include <cmath>

namespace auxft::personalize {
namespace {

TEST(FewShot, DistancesAreTheReferenceMeanReductions) {
  const std::vector<float> q{1, 0, 0, 0}, p{0, 2, 0, 0};
  EXPECT_NEAR(distance(Distance::cos, q.data(), p.data(), 4), 1.0, 1e-7);
  EXPECT_NEAR(distance(Distance::l1, q.data(), p.data(), 4), 3.0 / 4.0, 1e-7);   // mean |.|
  EXPECT_NEAR(distance(Distance::l2, q.data(), p.data(), 4), 5.0 / 4.0, 1e-7);   // mean (.)^2, not a norm
  const std::vector<float> a{1, 1}, b{2, 2};
  EXPECT_NEAR(distance(Distance::cos, a.data(), b.data(), 2), 0.0, 1e-7);
  const std::vector<float> z{0, 0};
  EXPECT_NEAR(distance(Distance::cos, z.data(), b.data(), 2), 1.0, 1e-7);  // eps guard, no NaN
}

TEST(FewShot, RunningMeans) {
  ConditionalLearner L;
  L.add({1, 0}, 3, 7);
  L.add({3, 2}, 3, 7);
  L.add({0, 6}, 3, 7);
  const auto p = L.prototypes();
  ASSERT_EQ(p.size(), 1u);
  EXPECT_EQ(p[0].count, 3);
  EXPECT_FLOAT_EQ(p[0].mean[0], 4.0f / 3.0f);
  EXPECT_FLOAT_EQ(p[0].mean[1], 8.0f / 3.0f);
}

TEST(FewShot, ConditionalPicksTheNearestInstanceOfTheCoarseClass) {
  ConditionalLearner L;
  // Coarse 3 (mug): instances 0 and 1; coarse 5 (bottle): instance 2.
  L.add({1, 0, 0}, 3, 0);
  L.add({0, 1, 0}, 3, 1);
  L.add({0.9f, 0.1f, 0}, 5, 2);
  EXPECT_EQ(L.classify({0.9f, 0.2f, 0}, 3), 0);
  EXPECT_EQ(L.classify({0.1f, 0.8f, 0}, 3), 1);
  // Conditioned on the coarse class: the bottle prototype is closest, but
  // a query detected as coarse 3 can only become 0 or 1.
  EXPECT_EQ(L.classify({0.9f, 0.1f, 0}, 3), 0);
  EXPECT_EQ(L.classify({0.1f, 0.8f, 0}, 5), 2);  // the only candidate
  // Unknown coarse class -> no fine label.
  EXPECT_EQ(L.classify({1, 0, 0}, 9), kNoFine);
  const auto prob = L.probabilities({0.9f, 0.2f, 0}, 3);
  ASSERT_EQ(prob.size(), 2u);
  EXPECT_NEAR(prob[0] + prob[1], 1.0, 1e-6);
  EXPECT_GT(prob[0], 0.99);  // 1/(d + 1e-5) makes each softmax near one-hot
}

TEST(FewShot, ConditionalCoarseFallbackWins) {
  ConditionalLearner L(/*consider_coarse=*/true);
  L.add({2, 0}, 3, 0);
  L.add({0, 2}, 3, 1);
  // The fallback is the centroid (1, 1) of all coarse-3 vectors, listed first.
  const auto p = L.prototypes();
  ASSERT_EQ(p.size(), 3u);
  EXPECT_EQ(p[0].fine, kNoFine);
  EXPECT_EQ(p[0].count, 2);
  EXPECT_FLOAT_EQ(p[0].mean[0], 1.0f);
  EXPECT_FLOAT_EQ(p[0].mean[1], 1.0f);
  // A query near the centroid: the fallback wins -> dropped.
  EXPECT_EQ(L.classify({1.05f, 0.95f}, 3), kNoFine);
  // Near an instance: that instance.
  EXPECT_EQ(L.classify({1.9f, 0.1f}, 3), 0);
  EXPECT_EQ(L.classify({0.1f, 2.1f}, 3), 1);
  // Without --coarse the same query gets a fine label.
  ConditionalLearner N(false);
  N.add({2, 0}, 3, 0);
  N.add({0, 2}, 3, 1);
  EXPECT_NE(N.classify({1.05f, 0.95f}, 3), kNoFine);
}

TEST(FewShot, ConditionalIsAMajorityVoteOfTheDistances) {
  // p0 = (0.01, 0, 0, 0), p1 = (0.1, 0.1, 0.1, 0.1), q = (0.02, 0.02, 0.02, 0.02):
  // cos prefers p1 (same direction, d = 0), l1 (0.0175 vs 0.08) and l2
  // (3.25e-4 vs 6.4e-3) prefer p0; the distances are small, so each softmax
  // of 1/(d + 1e-5) is one-hot and p0 wins 2 votes to 1.
  const std::vector<float> p0{0.01f, 0, 0, 0}, p1{0.1f, 0.1f, 0.1f, 0.1f}, q{0.02f, 0.02f, 0.02f, 0.02f};
  ConditionalLearner L;
  L.add(p0, 0, 0);
  L.add(p1, 0, 1);
  EXPECT_EQ(L.classify(q, 0), 0);
  const auto prob = L.probabilities(q, 0);
  EXPECT_NEAR(prob[0], 2.0 / 3.0, 1e-4);
  ConditionalLearner C(false, {Distance::cos});
  C.add(p0, 0, 0);
  C.add(p1, 0, 1);
  EXPECT_EQ(C.classify(q, 0), 1);
}

TEST(FewShot, ProtonetsAreFlatAndDifferByDistance) {
  auto cosnet = make_learner("protonet-cos", false);
  auto l2net = make_learner("protonet-l2", false);
  for (auto* n : {cosnet.get(), l2net.get()}) {
    n->add({1, 0, 0, 0}, 0, 0);
    n->add({10, 10, 10, 10}, 4, 1);
  }
  // Not conditioned: the coarse class passed with the query is ignored.
  EXPECT_EQ(cosnet->classify({2, 2, 2, 2}, 0), 1);
  EXPECT_EQ(l2net->classify({2, 2, 2, 2}, 0), 0);
  EXPECT_EQ(l2net->classify({9, 9, 9, 9}, 0), 1);
  // Unknown coarse class still gets a label (flat).
  EXPECT_EQ(l2net->classify({9, 9, 9, 9}, 77), 1);
}

TEST(FewShot, SimpleShotNormalises) {
  auto ss = make_learner("simpleshot", false);
  auto l2 = make_learner("protonet-l2", false);
  for (auto* n : {ss.get(), l2.get()}) {
    n->add({1, 0}, 0, 0);
    n->add({0, 10}, 0, 1);
  }
  // q = (3, 1): by mean squared error nearer (1, 0) [2.5] than (0, 10) [45];
  // normalised, q/|q| = (0.949, 0.316) is nearer (1, 0) too. q = (1, 3):
  // raw l2 says (1, 0) [4.5 vs 24.5], normalised says (0, 1).
  EXPECT_EQ(ss->classify({3, 1}, 0), 0);
  EXPECT_EQ(l2->classify({1, 3}, 0), 0);
  EXPECT_EQ(ss->classify({1, 3}, 0), 1);
}

TEST(FewShot, FlatCoarseFallbackKeysDoNotCollideWithFineZero) {
  // The reference keys coarse fallbacks as -c, so coarse 0 -> key 0 = fine 0.
  auto n = make_learner("protonet-l2", true);
  n->add({4, 0}, 0, 0);
  n->add({0, 4}, 0, 1);
  const auto p = n->prototypes();
  ASSERT_EQ(p.size(), 3u);  // fallback(coarse 0), fine 0, fine 1
  EXPECT_EQ(p[0].fine, kNoFine);
  EXPECT_FLOAT_EQ(p[1].mean[0], 4.0f);  // fine 0 untouched by the fallback
  EXPECT_EQ(n->classify({2.1f, 1.9f}, 0), kNoFine);  // nearest: the centroid (2, 2)
  EXPECT_EQ(n->classify({3.9f, 0.2f}, 0), 0);
}

TEST(FewShot, TiesGoToTheFirstPrototype) {
  ConditionalLearner L;
  L.add({1, 0}, 0, 5);
  L.add({0, 1}, 0, 6);
  EXPECT_EQ(L.classify({1, 1}, 0), 5);
  auto n = make_learner("protonet-l2", false);
  n->add({1, 0}, 0, 5);
  n->add({0, 1}, 0, 6);
  EXPECT_EQ(n->classify({1, 1}, 0), 5);
}

TEST(FewShot, LoadRestoresTheSameDecisions) {
  ConditionalLearner L(true);
  L.add({2, 0}, 3, 0);
  L.add({0, 2}, 3, 1);
  L.add({5, 5}, 1, 2);
  ConditionalLearner R(true);
  R.load(L.prototypes());
  for (const std::vector<float>& q : {std::vector<float>{1.9f, 0.1f}, {1.0f, 1.0f}, {0, 2}})
    EXPECT_EQ(R.classify(q, 3), L.classify(q, 3));
  // Coarse 1 holds one vector: its fallback equals the instance, ties go to
  // the fallback (listed first) in both.
  EXPECT_EQ(R.classify({5, 5}, 1), kNoFine);
  EXPECT_EQ(L.classify({5, 5}, 1), kNoFine);
  ConditionalLearner F(false);
  F.load(L.prototypes());  // fallbacks dropped without --coarse
  EXPECT_EQ(F.classify({5, 5}, 1), 2);
  EXPECT_EQ(F.prototypes().size(), 3u);
}

TEST(FewShot, BadInputsThrow) {
  ConditionalLearner L;
  L.add({1, 2, 3}, 0, 0);
  EXPECT_THROW(L.add({1, 2}, 0, 0), std::invalid_argument);
  EXPECT_THROW(L.add({1, 2, 3}, 0, -1), std::invalid_argument);
  EXPECT_THROW(L.classify({1, 2}, 0), std::invalid_argument);
  EXPECT_THROW(make_learner("knn", false), std::invalid_argument);
}

}  // namespace
}  // namespace auxft::personalize
