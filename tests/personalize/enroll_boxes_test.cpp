// What `personalize enroll` enrols (personalize/enroll_boxes.h) and the
// store's remove / rename (personalize/store.h).
#include "personalize/enroll_boxes.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "personalize/store.h"
#include "tests/support/error_message.h"
#include "tests/support/temp_dirs.h"

namespace auxft::personalize {
namespace {

namespace fs = std::filesystem;
using auxft::testing::error_message;

fs::path dir() { return auxft::testing::process_temp_dir("enroll_boxes"); }

// A POD-style yaml: fine names, coarse_names with ids that are not the model's, idmap.
std::string write_pod_yaml() {
  const fs::path p = dir() / "pod.yaml";
  std::ofstream(p) << "fine_names:\n  0: mug1\n  1: mug2\n  2: ball1\n"
                   << "coarse_names:\n  0: bottle\n  3: mug\n  1: fruit\n  2: glasses\n  4: ball\n"
                   << "idmap:\n  0: 3\n  1: 3\n  2: 4\n";
  return p.string();
}

const std::vector<std::string> kModel = {"person", "ball", "mug"};  // mug is 2 here, 3 in the yaml

TEST(EnrolBoxes, CoarseByNameOrNumber) {
  EXPECT_EQ(parse_coarse("mug", kModel), 2);
  EXPECT_EQ(parse_coarse("1", kModel), 1);
  EXPECT_EQ(error_message([] { parse_coarse("cup", kModel); }),
            "--coarse 'cup': not a class of the model (0 person, 1 ball, 2 mug)");
  EXPECT_EQ(error_message([] { parse_coarse("3", kModel); }),
            "--coarse '3': not a class of the model (0 person, 1 ball, 2 mug)");
}

TEST(EnrolBoxes, LabelFileAndYamlGiveTheFineNameAndTheYamlsCoarseClass) {
  const fs::path labels = dir() / "mug2_0.txt";
  std::ofstream(labels) << "1 0.5 0.5 0.5 0.25\n";
  EnrolOptions o;
  o.labels = labels.string();
  o.fine_names = write_pod_yaml();
  const std::vector<EnrolBox> b = enrol_boxes(o, 200, 100, kModel);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(b[0].name, "mug2");
  ASSERT_TRUE(b[0].coarse.has_value());
  EXPECT_EQ(*b[0].coarse, 2);  // the yaml's 3 'mug' is the model's class 2 'mug'
  EXPECT_EQ(b[0].coarse_from, o.fine_names);
  EXPECT_FLOAT_EQ(b[0].box.x0, 50);
  EXPECT_FLOAT_EQ(b[0].box.y0, 37.5f);
  EXPECT_FLOAT_EQ(b[0].box.x1, 150);
  EXPECT_FLOAT_EQ(b[0].box.y1, 62.5f);
  // --coarse overrides the yaml.
  o.coarse = "ball";
  EXPECT_EQ(*enrol_boxes(o, 200, 100, kModel)[0].coarse, 1);
  // A coarse class the model lacks is an error naming the yaml, not a guess.
  EXPECT_EQ(error_message([&] { enrol_boxes({"", "", labels.string(), o.fine_names, ""}, 200, 100, {"cat", "dog"}); }),
            o.fine_names + ": fine class 1 'mug2' maps to coarse class 3 'mug', which is not a class of the model "
                           "(0 cat, 1 dog); pass --coarse");
}

TEST(EnrolBoxes, NoDefaultName) {
  EXPECT_EQ(error_message([] { enrol_boxes({"1,2,3,4", "", "", "", ""}, 10, 10, kModel); }),
            "enroll: name the instance with --name \"my mug\" (or give --labels with --fine-names data.yaml)");
  const fs::path labels = dir() / "x.txt";
  std::ofstream(labels) << "4 0.5 0.5 0.5 0.5\n";
  EXPECT_EQ(error_message([&] { enrol_boxes({"", "", labels.string(), "", ""}, 10, 10, kModel); }),
            "enroll: " + labels.string() + " holds fine class ids; pass --fine-names data.yaml for their names, or --name");
  const std::string yaml = write_pod_yaml();
  EXPECT_EQ(error_message([&] { enrol_boxes({"", "", labels.string(), yaml, ""}, 10, 10, kModel); }),
            labels.string() + ": class id 4 has no name in " + yaml + " (3 fine names)");
}

TEST(EnrolBoxes, BoxOrTheWholeImage) {
  const std::vector<EnrolBox> b = enrol_boxes({"1,2,30,40", "my mug", "", "", "mug"}, 64, 48, kModel);
  ASSERT_EQ(b.size(), 1u);
  EXPECT_EQ(b[0].name, "my mug");
  EXPECT_FLOAT_EQ(b[0].box.x1, 30);
  EXPECT_EQ(*b[0].coarse, 2);
  EXPECT_EQ(b[0].coarse_from, "--coarse");
  const std::vector<EnrolBox> crop = enrol_boxes({"", "my mug", "", "", ""}, 64, 48, kModel);
  EXPECT_FLOAT_EQ(crop[0].box.x0, 0);
  EXPECT_FLOAT_EQ(crop[0].box.y0, 0);
  EXPECT_FLOAT_EQ(crop[0].box.x1, 64);
  EXPECT_FLOAT_EQ(crop[0].box.y1, 48);
  EXPECT_FALSE(crop[0].coarse.has_value());  // the detector's class for the box
}

TEST(StoreEdit, RemoveRenameRoundTripKeepsFineIdsAndDates) {
  PrototypeStore s;
  s.enroll("my mug", 3, "mug", {1, 2});
  s.enroll("red ball", 4, "ball", {0, 1});
  s.enroll("keys", 5, "keys", {1, 1});
  EXPECT_EQ(s.instances[0].enrolled.size(), 20u);  // 2025-01-31T09:12:03Z
  EXPECT_EQ(s.instances[0].enrolled.back(), 'Z');
  s.remove("red ball");
  s.rename("keys", "house keys");
  const std::string p = (dir() / "edit.json").string();
  s.save(p);
  const PrototypeStore r = PrototypeStore::load(p);
  ASSERT_EQ(r.instances.size(), 2u);
  EXPECT_EQ(r.instances[1].name, "house keys");
  EXPECT_EQ(r.instances[1].fine, 2);  // not renumbered
  EXPECT_EQ(r.instances[0].enrolled, s.instances[0].enrolled);
  EXPECT_EQ(error_message([&] { s.remove("red ball"); }), "no instance 'red ball' (instances: 'my mug' 'house keys')");
  EXPECT_EQ(error_message([&] { s.rename("my mug", "house keys"); }),
            "rename 'my mug': an instance 'house keys' exists already");
  // A new instance after a removal takes a fresh fine id.
  s.enroll("pen", 1, "pen", {2, 2});
  EXPECT_EQ(s.find("pen")->fine, 3);
}

}  // namespace
}  // namespace auxft::personalize
