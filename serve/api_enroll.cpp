// POST /api/enroll: a box on an image the server has (image_id from detect)
// or one uploaded with it (multipart: file `image`, text fields box, name,
// coarse) -> the instance, added to the store atomically (docs/serve.md).
#include <chrono>
#include <optional>

#include "serve/json_errors.h"
#include "serve/names.h"
#include "serve/request_fields.h"
#include "serve/routes.h"

namespace auxft::serve {
namespace {

struct EnrollRequest {
  cv::Mat image;
  EnrollFields fields;
};

EnrollRequest from_json(ServerContext& ctx, const httplib::Request& req) {
  EnrollRequest r{cv::Mat(), enroll_fields_from_json(req.body)};
  const std::optional<cv::Mat> img = ctx.images.get(r.fields.image_id);
  if (!img)
    throw ApiError(404, "image_id: no such image (the server keeps the last 16 detect uploads; run detect again)");
  r.image = *img;
  return r;
}

EnrollRequest from_form(ServerContext& ctx, const httplib::Request& req) {
  EnrollRequest r;
  double decode_ms = 0;
  r.image = uploaded_image(ctx, req, decode_ms);
  r.fields = enroll_fields_from_form(req);
  return r;
}

}  // namespace

void add_enroll_routes(httplib::Server& svr, ServerContext& ctx) {
  svr.Post("/api/enroll", guarded([&ctx](const httplib::Request& req, httplib::Response& res) {
    const auto t0 = std::chrono::steady_clock::now();
    require_token(ctx, req);
    const EnrollRequest r = req.is_multipart_form_data() ? from_form(ctx, req) : from_json(ctx, req);
    check_name(r.fields.name, "name");
    const std::optional<int> coarse = coarse_class(r.fields.coarse, ctx.engine.model().names());
    EnrollTiming t;
    const personalize::StoreInstance s = ctx.engine.enroll(r.image, r.fields.box, r.fields.name, coarse, t);
    const double total = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    send_json(res, 200,
              {{"instance",
                {{"name", s.name}, {"fine", s.fine}, {"coarse", s.coarse}, {"coarse_name", s.coarse_name}, {"count", s.count}}},
               {"timing_ms", {{"features", t.features}, {"store", t.store}, {"total", total}}}});
  }));
}

}  // namespace auxft::serve
