#include "server/cli/configure.hpp"

#include <algorithm>
#include <string>
#include <utility>
#include <vector>

namespace crowddrone::server {

namespace {

// --set KEY=V,KEY=V: a comma starts a new item only where KEY= follows, so a
// value may hold commas (study.plan=a:b:1,a:c:1).
std::vector<std::string> split_sets(const std::string& text) {
  std::vector<std::string> items;
  std::size_t pos = 0;
  while (pos <= text.size()) {
    const std::size_t comma = std::min(text.find(',', pos), text.size());
    std::string item = text.substr(pos, comma - pos);
    const std::size_t eq = item.find('=');
    const bool starts_key = eq != std::string::npos && item.find(':') > eq;
    if (!items.empty() && !starts_key)
      items.back() += "," + item;
    else
      items.push_back(std::move(item));
    pos = comma + 1;
  }
  return items;
}

}  // namespace

Config configure(const Options& opts, const std::filesystem::path& cdir) {
  Config config = load_config(cdir / "crowddrone.json");
  if (auto file = opts.get("config")) config = load_config(*file, config);
  const std::pair<const char*, const char*> flags[] = {{"port", "server.port"},
                                                       {"bind", "server.bind"},
                                                       {"threads", "server.threads"},
                                                       {"db", "database"},
                                                       {"scenario", "run.scenario"},
                                                       {"aggregator", "run.aggregator"},
                                                       {"bots", "run.bots"},
                                                       {"seed", "run.seed"},
                                                       {"static-dir", "server.static_dir"},
                                                       {"log-level", "server.log_level"},
                                                       {"plan", "study.plan"}};
  for (const auto& [flag, key] : flags)
    if (auto v = opts.get(flag)) set_config_value(config, key, *v);
  if (opts.has("study")) config.study.enabled = true;
  if (auto sets = opts.get("set")) {
    for (const std::string& item : split_sets(*sets)) {
      const std::size_t eq = item.find('=');
      if (eq == std::string::npos)
        throw ConfigError("--set: expected KEY=VALUE, got '" + item + "'");
      set_config_value(config, item.substr(0, eq), item.substr(eq + 1));
    }
  }
  validate(config);
  return config;
}

}  // namespace crowddrone::server
