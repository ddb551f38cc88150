// Unit tests of the service's small parts: the ListJobs filter, the error mapping to
// grpc::Status details (decoded as a googleapis client would), the config file, the task
// queue's block order.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/match.h"
#include "alicebench/v1/rpc_status.pb.h"
#include "grpcpp/support/status.h"
#include "gtest/gtest.h"
#include "server/config.h"
#include "server/errors.h"
#include "server/job_filter.h"
#include "server/task_queue.h"

namespace alicebench {
namespace {

TEST(JobFilterTest, AcceptsTheDocumentedTerms) {
  absl::StatusOr<JobFilter> f = ParseJobFilter("");
  ASSERT_TRUE(f.ok());
  EXPECT_EQ(f->state, std::nullopt);
  EXPECT_EQ(f->label, "");
  f = ParseJobFilter("state = RUNNING");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->state, JobState::kRunning);
  f = ParseJobFilter(R"(labels.suite = "nightly run" AND state=SUCCEEDED)");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->label, "suite=nightly run");
  EXPECT_EQ(f->state, JobState::kSucceeded);
  f = ParseJobFilter(R"(labels.k = "a \"quoted\" \\ value")");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->label, R"(k=a "quoted" \ value)");
  f = ParseJobFilter("labels.team=b");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->label, "team=b");
}

// AIP-160's "has" on a label: labels.KEY:* (service.proto documents it for ListJobs).
TEST(JobFilterTest, AcceptsHasLabelTerms) {
  for (const std::string& text : {std::string("labels.suite:*"), std::string("labels.suite : *"),
                                  std::string("  labels.suite:*  ")}) {
    absl::StatusOr<JobFilter> f = ParseJobFilter(text);
    ASSERT_TRUE(f.ok()) << text << ": " << f.status();
    EXPECT_EQ(f->label_key, "suite") << text;
    EXPECT_EQ(f->label, "") << text;
    EXPECT_EQ(f->state, std::nullopt) << text;
  }
  absl::StatusOr<JobFilter> f =
      ParseJobFilter(R"(labels.team-a:* AND state = FAILED AND labels.suite = "x y")");
  ASSERT_TRUE(f.ok()) << f.status();
  EXPECT_EQ(f->label_key, "team-a");
  EXPECT_EQ(f->label, "suite=x y");
  EXPECT_EQ(f->state, JobState::kFailed);
  for (const char* bad :
       {"labels.suite:", "labels.suite:x", "labels.suite:\"*\"", "state:*", "labels.:*", ":*",
        "labels.suite = *", "labels.a:* AND labels.b:*", "labels.suite::*", "labels.suite:**",
        "* = x"}) {
    absl::StatusOr<JobFilter> r = ParseJobFilter(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_TRUE(absl::StartsWith(r.status().message(), "filter: at character ")) << r.status();
  }
}

TEST(JobFilterTest, RejectsEverythingElseNamingTheFilter) {
  for (const std::string& bad : std::vector<std::string>{"state", "state =", "= RUNNING", "state = DONE", "state == RUNNING", "state != RUNNING",
        "state = RUNNING OR state = QUEUED", "state = RUNNING AND", "AND state = RUNNING",
        "labels. = x", "labels.a = \"unterminated", "name = x", "state = RUNNING state = QUEUED",
        "labels.a = x AND labels.b = y", "state = QUEUED AND state = RUNNING", "state = (RUNNING)",
        std::string(2000, 'a')}) {
    absl::StatusOr<JobFilter> f = ParseJobFilter(bad);
    ASSERT_FALSE(f.ok()) << bad;
    EXPECT_EQ(f.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_TRUE(absl::StartsWith(f.status().message(), "filter: ")) << f.status();
  }
}

// Decodes what ToGrpcStatus put in the details, as any client with the googleapis
// definitions would (same field numbers, same type URLs).
struct Decoded {
  int code = 0;
  std::string reason, domain, field, description;
};
Decoded Decode(const grpc::Status& g) {
  Decoded d;
  v1::RpcStatus st;
  EXPECT_TRUE(st.ParseFromString(g.error_details()));
  d.code = st.code();
  EXPECT_EQ(st.message(), g.error_message());
  for (const auto& any : st.details()) {
    if (any.type_url() == "type.googleapis.com/google.rpc.ErrorInfo") {
      v1::ErrorInfo info;
      EXPECT_TRUE(info.ParseFromString(any.value()));
      d.reason = info.reason();
      d.domain = info.domain();
    } else if (any.type_url() == "type.googleapis.com/google.rpc.BadRequest") {
      v1::BadRequest bad;
      EXPECT_TRUE(bad.ParseFromString(any.value()));
      EXPECT_EQ(bad.field_violations_size(), 1);
      d.field = bad.field_violations(0).field();
      d.description = bad.field_violations(0).description();
    } else {
      ADD_FAILURE() << "unexpected detail " << any.type_url();
    }
  }
  return d;
}

TEST(ErrorsTest, EngineErrorsGetTheRequestFieldAndAReason) {
  const absl::Status engine =
      FieldError(absl::StatusCode::kInvalidArgument, "system.A", "expected 3x3, got 3x2");
  const grpc::Status g = ToGrpcStatus(InRequestField(engine, "spec.", kReasonInvalidSpec));
  EXPECT_EQ(g.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_EQ(g.error_message(), "spec.system.A: expected 3x3, got 3x2");
  const Decoded d = Decode(g);
  EXPECT_EQ(d.code, 3);
  EXPECT_EQ(d.reason, "INVALID_SPEC");
  EXPECT_EQ(d.domain, "alicebench");
  EXPECT_EQ(d.field, "spec.system.A");
  EXPECT_EQ(d.description, "expected 3x3, got 3x2");
}

TEST(ErrorsTest, MessagesWithoutAPathNameTheWholeField) {
  // The parser's "spec" names the whole document, which is the request field itself.
  const grpc::Status g = ToGrpcStatus(InRequestField(
      FieldError(absl::StatusCode::kInvalidArgument, "spec", "line 3: unexpected '='"),
      "spec_text.", kReasonInvalidSpec));
  const Decoded d = Decode(g);
  EXPECT_EQ(d.field, "spec_text");
  EXPECT_EQ(g.error_message(), "spec_text: line 3: unexpected '='");
  const grpc::Status h = ToGrpcStatus(InRequestField(
      absl::InvalidArgumentError("not a path here: x"), "spec.", kReasonInvalidSpec));
  EXPECT_EQ(Decode(h).field, "spec");
  // Without a FieldError payload the message is not parsed for a path, however it starts.
  const grpc::Status i = ToGrpcStatus(
      InRequestField(absl::InvalidArgumentError("system.A: x"), "spec.", kReasonInvalidSpec));
  EXPECT_EQ(Decode(i).field, "spec");
  EXPECT_EQ(i.error_message(), "spec: system.A: x");
}

TEST(ErrorsTest, DefaultsAndExplicitReasons) {
  // No reason attached: derived from the code; INVALID_ARGUMENT's field from its payload.
  Decoded d = Decode(ToGrpcStatus(
      FieldError(absl::StatusCode::kInvalidArgument, "quantiles[2]", "1.5 is outside")));
  EXPECT_EQ(d.reason, "INVALID_REQUEST");
  EXPECT_EQ(d.field, "quantiles[2]");
  EXPECT_EQ(d.description, "1.5 is outside");
  d = Decode(ToGrpcStatus(absl::DeadlineExceededError("slow")));
  EXPECT_EQ(d.reason, "DEADLINE_EXCEEDED");
  EXPECT_EQ(d.field, "");
  d = Decode(ToGrpcStatus(WithReason(absl::ResourceExhaustedError("too big"), "LIMIT_EXCEEDED",
                                     {{"limit", "max_queued_jobs"}})));
  EXPECT_EQ(d.reason, "LIMIT_EXCEEDED");
  EXPECT_EQ(ToGrpcStatus(absl::OkStatus()).error_code(), grpc::StatusCode::OK);
  // Every canonical code keeps its number.
  for (int c = 1; c <= 16; ++c) {
    const auto code = static_cast<absl::StatusCode>(c);
    EXPECT_EQ(static_cast<int>(ToGrpcStatus(absl::Status(code, "x")).error_code()), c);
  }
}

// An error without a FieldError payload names no field: the message is never parsed, however
// much its start looks like a path.
TEST(ErrorsTest, APlainMessageNamesNoField) {
  for (const char* message :
       {"algorithms[1].alice.alpha: must be < 1", "job job-1: not found", ": x", "nothing",
        "JSON: number overflow", "system.A: expected 3x3"}) {
    EXPECT_FALSE(FieldOfError(absl::InvalidArgumentError(message)).has_value()) << message;
    EXPECT_EQ(Decode(ToGrpcStatus(absl::InvalidArgumentError(message))).field, "") << message;
  }
}

// A FieldError carries its path and description as a payload; the message is built from them.
TEST(ErrorsTest, FieldOfAFieldError) {
  const absl::Status s =
      FieldError(absl::StatusCode::kInvalidArgument, "system.A", "expected 3x3: or 2x2");
  EXPECT_EQ(s.message(), "system.A: expected 3x3: or 2x2");
  std::optional<FieldErrorInfo> f = FieldOfError(s);
  ASSERT_TRUE(f.has_value());
  EXPECT_EQ(f->path, "system.A");
  EXPECT_EQ(f->description, "expected 3x3: or 2x2");
  // "(root)" is not a path a client can address: the whole field is meant.
  EXPECT_FALSE(FieldOfError(FieldError(absl::StatusCode::kInvalidArgument, "(root)", "x")));
  const grpc::Status g = ToGrpcStatus(InRequestField(s, "spec.", kReasonInvalidSpec));
  EXPECT_EQ(g.error_message(), "spec.system.A: expected 3x3: or 2x2");
  EXPECT_EQ(Decode(g).field, "spec.system.A");
  EXPECT_EQ(Decode(g).description, "expected 3x3: or 2x2");
}

TEST(ConfigTest, ParsesEveryKeyAndRejectsUnknownOnes) {
  absl::StatusOr<ServerConfig> c = ParseServerConfig(R"(
[server]
listen = "127.0.0.1:7340"
db = "/tmp/x.db"
backup_dir = "/tmp/x-backups"
threads = 3
block_size = 8
lease_ms = 2500
shutdown_grace_ms = 1500
[limits]
max_trial_steps_per_job = 1000000
max_queued_jobs = 5
max_request_bytes = 33554432
max_spec_text_bytes = 2097152
max_wait_ms = 1000
watch_interval_ms = 50
[store]
read_connections = 2
sync_results = true
results_cache_mb = 64
)",
                                                     "test.toml");
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->listen, "127.0.0.1:7340");
  EXPECT_EQ(c->db, "/tmp/x.db");
  EXPECT_EQ(c->threads, 3);
  EXPECT_EQ(c->lease_ms, 2500);
  EXPECT_EQ(c->block_size, 8);
  EXPECT_EQ(c->shutdown_grace_ms, 1500);
  EXPECT_EQ(c->max_trial_steps_per_job, 1000000);
  EXPECT_EQ(c->max_queued_jobs, 5);
  EXPECT_EQ(c->max_request_bytes, 32 << 20);
  EXPECT_EQ(c->max_spec_text_bytes, 2 << 20);
  EXPECT_EQ(c->BackupDir(), "/tmp/x-backups");
  EXPECT_EQ(c->max_wait_ms, 1000);
  EXPECT_EQ(c->watch_interval_ms, 50);
  EXPECT_EQ(c->read_connections, 2);
  EXPECT_TRUE(c->sync_results);
  EXPECT_EQ(c->results_cache_mb, 64);

  struct Bad {
    const char* text;
    const char* mentions;
  };
  for (const Bad& b : {Bad{"[server]\nthreads = \"two\"\n", "server.threads"},
                       Bad{"[server]\nport = 1\n", "server.port"},
                       Bad{"[serve]\n", "serve"},
                       Bad{"[server]\nthreads = -1\n", "server.threads"},
                       Bad{"[server]\nlease_ms = 10\n", "server.lease_ms"},
                       Bad{"[limits]\nmax_queued_jobs = 0\n", "limits.max_queued_jobs"},
                       Bad{"[store]\nsync_results = 1\n", "store.sync_results"},
                       Bad{"[limits]\nmax_request_bytes = 100\n", "limits.max_request_bytes"},
                       Bad{"[limits]\nmax_request_bytes = 4294967296\n",
                           "limits.max_request_bytes"},
                       Bad{"[limits]\nmax_spec_text_bytes = 0\n", "limits.max_spec_text_bytes"},
                       Bad{"[limits]\nmax_spec_text_bytes = 8388608\n",
                           "limits.max_spec_text_bytes"},
                       Bad{"[server]\nbackup_dir = 3\n", "server.backup_dir"},
                       Bad{"[store]\nresults_cache_mb = -1\n", "store.results_cache_mb"},
                       Bad{"[store]\nresults_cache_mb = 1099511627776\n", "store.results_cache_mb"},
                       Bad{"[server\nthreads = 1\n", "test.toml"},
                       Bad{"threads = 1\n", "threads"}}) {
    absl::StatusOr<ServerConfig> r = ParseServerConfig(b.text, "test.toml");
    ASSERT_FALSE(r.ok()) << b.text;
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_TRUE(absl::StrContains(r.status().message(), b.mentions)) << r.status();
  }
  EXPECT_EQ(LoadServerConfig("/nonexistent/x.toml").status().code(), absl::StatusCode::kNotFound);

  // The defaults: backups next to the database, requests of gRPC's usual 4 MiB.
  ServerConfig d;
  d.db = "/var/lib/alicebench/alicebench.db";
  EXPECT_EQ(d.BackupDir(), "/var/lib/alicebench/backups");
  d.db = "alicebench.db";
  EXPECT_EQ(d.BackupDir(), "backups");
  EXPECT_EQ(d.max_request_bytes, 4 << 20);
  EXPECT_TRUE(ValidateServerConfig(d).ok());
}

TEST(ConfigTest, ThreadsZeroIsLeaseOnlyAndAbsentIsEveryCoreButOne) {
  absl::StatusOr<ServerConfig> zero = ParseServerConfig("[server]\nthreads = 0\n", "test.toml");
  ASSERT_TRUE(zero.ok()) << zero.status();
  EXPECT_EQ(zero->EffectiveThreads(), 0);
  EXPECT_TRUE(ValidateServerConfig(*zero).ok());
  absl::StatusOr<ServerConfig> absent = ParseServerConfig("[server]\n", "test.toml");
  ASSERT_TRUE(absent.ok()) << absent.status();
  EXPECT_EQ(absent->threads, ServerConfig::kAutoThreads);
  EXPECT_EQ(absent->EffectiveThreads(),
            std::max(1, static_cast<int>(std::thread::hardware_concurrency()) - 1));
}

TEST(TaskQueueTest, FifoAndDropJob) {
  InMemoryTaskQueue q;
  q.Push({{"a", 0, 0, 4}, {"b", 0, 0, 4}, {"a", 1, 0, 4}, {"a", 0, 4, 4}});
  EXPECT_EQ(q.Pending(), 4);
  EXPECT_EQ(q.DropJob("a").size(), 3u);
  EXPECT_EQ(q.Pending(), 1);
  q.Push({{"c", 0, 0, 1}});
  auto t = q.TryPop();
  ASSERT_TRUE(t.has_value());
  EXPECT_EQ(t->job_id, "b");
  t = q.TryPop();
  ASSERT_TRUE(t.has_value());
  EXPECT_EQ(t->job_id, "c");
  EXPECT_FALSE(q.TryPop().has_value());
}

TEST(TaskQueueTest, TryPopIfTakesTheOldestAcceptedTaskAndKeepsTheOthersInOrder) {
  InMemoryTaskQueue q;
  q.Push({{"a", 0, 0, 4}, {"b", 0, 0, 4}, {"b", 1, 0, 4}, {"a", 0, 4, 4}});
  auto t = q.TryPopIf([](const Task& x) { return x.job_id == "b"; });
  ASSERT_TRUE(t.has_value());
  EXPECT_EQ(t->job_id, "b");
  EXPECT_EQ(t->algorithm, 0);
  EXPECT_FALSE(q.TryPopIf([](const Task& x) { return x.job_id == "c"; }).has_value());
  EXPECT_EQ(q.Pending(), 3);
  const std::vector<Task> dropped = q.DropJob("a");
  ASSERT_EQ(dropped.size(), 2u);
  EXPECT_EQ(dropped[0].first, 0);
  EXPECT_EQ(dropped[1].first, 4);
  t = q.TryPop();
  ASSERT_TRUE(t.has_value());
  EXPECT_EQ(t->job_id, "b");
  EXPECT_EQ(t->algorithm, 1);
}

TEST(TaskQueueTest, ExecutorRunsEveryTaskOnAtMostItsThreads) {
  InMemoryTaskQueue q;
  std::atomic<int> running{0}, peak{0}, ran{0};
  {
    LocalExecutor ex(&q, 2, [&](const Task&) {
      const int now = ++running;
      int p = peak.load();
      while (now > p && !peak.compare_exchange_weak(p, now)) {
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
      --running;
      ++ran;
    });
    std::vector<Task> tasks;
    for (int i = 0; i < 40; ++i) tasks.push_back({"j", 0, i, 1});
    q.Push(tasks);
    ex.Notify(40);
    for (int i = 0; i < 2000 && ran.load() < 40; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    ex.Stop();
  }
  EXPECT_EQ(ran.load(), 40);
  EXPECT_LE(peak.load(), 2);
  EXPECT_GE(peak.load(), 1);
}

}  // namespace
}  // namespace alicebench
