// The credentials chain (credentials.hpp).
#include "server/mturk/credentials.hpp"

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>

namespace crowddrone::server::mturk {
namespace {

std::optional<std::string> env(const char* name) {
  const char* v = std::getenv(name);
  if (v == nullptr || *v == '\0') return std::nullopt;
  return std::string(v);
}

std::string_view trim(std::string_view s) {
  const auto first = s.find_first_not_of(" \t\r");
  if (first == std::string_view::npos) return {};
  const auto last = s.find_last_not_of(" \t\r");
  return s.substr(first, last - first + 1);
}

}  // namespace

Credentials parse_credentials_file(std::string_view text, std::string_view profile,
                                   std::string_view where) {
  Credentials c;
  bool in_profile = false, found = false;
  std::size_t start = 0;
  while (start <= text.size()) {
    std::size_t end = text.find('\n', start);
    if (end == std::string_view::npos) end = text.size();
    std::string_view line = trim(text.substr(start, end - start));
    start = end + 1;
    if (line.empty() || line.front() == '#' || line.front() == ';') continue;
    if (line.front() == '[') {
      const auto close = line.find(']');
      // "[profile name]" is the config file's spelling; the credentials file uses "[name]".
      std::string_view name =
          trim(line.substr(1, close == std::string_view::npos ? line.size() - 1 : close - 1));
      if (name.starts_with("profile ")) name = trim(name.substr(8));
      in_profile = name == profile;
      found = found || in_profile;
      continue;
    }
    if (!in_profile) continue;
    const auto eq = line.find('=');
    if (eq == std::string_view::npos) continue;
    const std::string_view key = trim(line.substr(0, eq));
    const std::string value(trim(line.substr(eq + 1)));
    if (key == "aws_access_key_id") c.access_key_id = value;
    if (key == "aws_secret_access_key") c.secret_access_key = value;
    if (key == "aws_session_token") c.session_token = value;
  }
  const std::string in = " in " + std::string(where);
  if (!found) throw CredentialsError("no profile '" + std::string(profile) + "'" + in);
  if (c.access_key_id.empty() || c.secret_access_key.empty())
    throw CredentialsError("profile '" + std::string(profile) + "'" + in +
                           " needs both aws_access_key_id and aws_secret_access_key");
  return c;
}

FoundCredentials find_credentials(const std::optional<std::string>& profile) {
  const auto key = env("AWS_ACCESS_KEY_ID");
  const auto secret = env("AWS_SECRET_ACCESS_KEY");
  if (!profile && (key || secret)) {
    if (!key || !secret)
      throw CredentialsError(std::string(key ? "AWS_ACCESS_KEY_ID is set but not "
                                               "AWS_SECRET_ACCESS_KEY"
                                             : "AWS_SECRET_ACCESS_KEY is set but not "
                                               "AWS_ACCESS_KEY_ID"));
    return {{*key, *secret, env("AWS_SESSION_TOKEN").value_or("")}, "environment"};
  }
  const std::string name = profile ? *profile : env("AWS_PROFILE").value_or("default");
  std::filesystem::path file;
  if (const auto f = env("AWS_SHARED_CREDENTIALS_FILE")) {
    file = *f;
  } else if (const auto home = env("HOME")) {
    file = std::filesystem::path(*home) / ".aws" / "credentials";
  } else {
    throw CredentialsError(
        "no AWS credentials: set AWS_ACCESS_KEY_ID and AWS_SECRET_ACCESS_KEY, or "
        "AWS_SHARED_CREDENTIALS_FILE (HOME is not set)");
  }
  std::ifstream in(file, std::ios::binary);
  if (!in)
    throw CredentialsError("no AWS credentials: AWS_ACCESS_KEY_ID is not set and " + file.string() +
                           " cannot be read (profile '" + name + "')");
  std::ostringstream text;
  text << in.rdbuf();
  return {parse_credentials_file(text.str(), name, file.string()),
          "profile '" + name + "' in " + file.string()};
}

}  // namespace crowddrone::server::mturk
