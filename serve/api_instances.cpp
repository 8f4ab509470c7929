// The store's instances: GET /api/instances, DELETE /api/instances/{name},
// POST /api/instances/{name}/rename {"to": "new name"} (docs/serve.md). The
// name in the path arrives URL-decoded; a name is never a path here.
#include <nlohmann/json.hpp>

#include "serve/json_errors.h"
#include "serve/names.h"
#include "serve/request_fields.h"
#include "serve/routes.h"

namespace auxft::serve {
namespace {

using nlohmann::json;

json instance_json(const personalize::StoreInstance& s) {
  return {{"name", s.name},   {"fine", s.fine},         {"coarse", s.coarse}, {"coarse_name", s.coarse_name},
          {"count", s.count}, {"enrolled", s.enrolled}, {"updated", s.updated}};
}

}  // namespace

void add_instance_routes(httplib::Server& svr, ServerContext& ctx) {
  svr.Get("/api/instances", guarded([&ctx](const httplib::Request&, httplib::Response& res) {
    json list = json::array();
    for (const auto& s : ctx.engine.instances()) list.push_back(instance_json(s));
    send_json(res, 200, {{"instances", list}});
  }));
  svr.Delete(R"(/api/instances/([^/]+))", guarded([&ctx](const httplib::Request& req, httplib::Response& res) {
    require_token(ctx, req);
    const std::string name = req.matches[1];
    ctx.engine.remove(name);
    send_json(res, 200, {{"removed", name}});
  }));
  svr.Post(R"(/api/instances/([^/]+)/rename)", guarded([&ctx](const httplib::Request& req, httplib::Response& res) {
    require_token(ctx, req);
    const std::string from = req.matches[1];
    const std::string to = rename_target_from_json(req.body);
    check_name(to, "to");
    ctx.engine.rename(from, to);
    send_json(res, 200, {{"renamed", from}, {"to", to}});
  }));
}

}  // namespace auxft::serve
