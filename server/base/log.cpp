#include "server/base/log.hpp"

#include <spdlog/sinks/stdout_color_sinks.h>

namespace crowddrone::server {

spdlog::logger& log() {
  static const std::shared_ptr<spdlog::logger> logger = [] {
    auto l = spdlog::stderr_color_mt("crowddrone");
    l->set_pattern("%Y-%m-%dT%H:%M:%S.%e %^%-5l%$ %v");
    l->flush_on(spdlog::level::warn);
    return l;
  }();
  return *logger;
}

bool set_log_level(std::string_view level) {
  const spdlog::level::level_enum l = spdlog::level::from_str(std::string(level));
  // from_str answers "off" for any unknown name: accept off only when asked.
  if (l == spdlog::level::off && level != "off") return false;
  log().set_level(l);
  return true;
}

}  // namespace crowddrone::server
