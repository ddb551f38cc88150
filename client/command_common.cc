#include "client/command_common.h"

#include <iostream>

#include "absl/time/time.h"
#include "client/exit_codes.h"
#include "google/protobuf/util/json_util.h"

namespace alicebench {

void AddCommon(CLI::App* cmd, Common* c) {
  cmd->add_option("--server", c->server, "Server address HOST:PORT")->envname("ALICEBENCH_SERVER");
  cmd->add_option("--deadline", c->deadline, "Deadline of each call, seconds")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  AddChannelFlags(cmd, &c->channel);
}

absl::StatusOr<std::unique_ptr<ServiceClient>> Connect(const Common& c) {
  if (c.server.empty()) {
    return absl::InvalidArgumentError("--server HOST:PORT (or ALICEBENCH_SERVER) is required");
  }
  return ServiceClient::Connect(c.server, absl::Seconds(c.deadline), c.channel);
}

int InputError(const std::string& cmd, const std::string& what) {
  std::cerr << "alicebench " << cmd << ": " << what << "\n";
  return kExitInput;
}

std::string Json(const google::protobuf::Message& m) {
  std::string out;
  google::protobuf::util::JsonPrintOptions opts;
  opts.add_whitespace = true;
  opts.preserve_proto_field_names = true;
  (void)google::protobuf::util::MessageToJsonString(m, &out, opts);
  return out;
}

}  // namespace alicebench
