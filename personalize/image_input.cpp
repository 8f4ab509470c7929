// Evaluation input and box maps (see image_input.h).
#include "personalize/image_input.h"

namespace auxft::personalize {

exporting::InputOptions eval_input(int imgsz) {
  exporting::InputOptions o;
  o.style = exporting::InputStyle::auxft_eval;
  o.imgsz = imgsz;
  return o;
}

PixelBox label_to_canvas(const data::Box& b, const data::Letterbox& lb) {
  const data::Box c = data::boxes_to_canvas({b}, lb).at(0);
  const float S = static_cast<float>(lb.size);
  return {(c.cx - c.w / 2) * S, (c.cy - c.h / 2) * S, (c.cx + c.w / 2) * S, (c.cy + c.h / 2) * S};
}

PixelBox canvas_to_original(const PixelBox& b, const data::Letterbox& lb) {
  PixelBox o = b;
  exporting::canvas_to_image(o.x0, o.y0, o.x1, o.y1, lb);
  return o;
}

PixelBox original_to_canvas(const PixelBox& b, const data::Letterbox& lb) {
  PixelBox c = b;
  exporting::image_to_canvas(c.x0, c.y0, c.x1, c.y1, lb);
  return c;
}

}  // namespace auxft::personalize
