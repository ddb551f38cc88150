#include "worker/controllers/controller.h"

#include "absl/strings/str_cat.h"
#include "worker/controllers/alice.h"
#include "worker/controllers/dean/estimation.h"
#include "worker/controllers/dean/nominal.h"
#include "worker/controllers/dean/ofu.h"
#include "worker/solvers/sls_synthesis.h"
#include "worker/controllers/dean/ts.h"

namespace alicebench {
namespace {

// u = K*(A_t) x: the LQR that knows A (the tracking oracle when A_t varies). It plays the same
// gains on the same states as the comparator, so its pathwise regret is exactly zero.
class OptimalController final : public Controller {
 public:
  explicit OptimalController(const Dynamics& dynamics) : dynamics_(dynamics) {}
  void Reset(const RandomStream&) override { counters_ = Counters{}; }
  void Act(int64_t t, const Vec& x_t, Vec* u_t) override {
    u_t->noalias() = dynamics_.ComparatorGain(t).lazyProduct(x_t);
  }
  void Observe(int64_t, const Vec&) override {}

 private:
  const Dynamics& dynamics_;
};

}  // namespace

v1::InformationContract ContractFor(const v1::AlgorithmSpec& spec) {
  v1::InformationContract c;
  switch (spec.params_case()) {
    case v1::AlgorithmSpec::kAlice:
      c.set_knows_b(true);
      c.set_knows_noise_scale(true);
      c.set_knows_cost(true);
      break;
    case v1::AlgorithmSpec::kOptimal:
      c.set_knows_b(true);
      c.set_knows_cost(true);
      c.set_knows_a(true);
      break;
    // The Dean baselines (worker/controllers/dean/dean_protocol.h): estimate A and B, get the prime's data.
    case v1::AlgorithmSpec::kNominal:
      return DeanContract(/*oracle_error=*/false);
    case v1::AlgorithmSpec::kOfu:
      return DeanContract(IsOracle(spec.ofu().error_bound()));
    case v1::AlgorithmSpec::kTs:
      return DeanContract(IsOracle(spec.ts().error_bound()));
    case v1::AlgorithmSpec::kSlsFir:
      return DeanContract(IsOracle(spec.sls_fir().error_bound()));
    case v1::AlgorithmSpec::kSlsCl:
      return DeanContract(IsOracle(spec.sls_cl().error_bound()));
    default:
      break;
  }
  return c;
}

absl::StatusOr<std::unique_ptr<Controller>> MakeController(const Experiment& e, int algorithm) {
  const AlgorithmSlot& slot = e.algorithms()[algorithm];
  const std::string field = absl::StrCat("algorithms[", algorithm, "]");
  switch (slot.spec.params_case()) {
    case v1::AlgorithmSpec::kAlice: {
      absl::StatusOr<AliceConfig> config =
          MakeAliceConfig(slot.spec.alice(), e, absl::StrCat(field, ".alice"));
      if (!config.ok()) return config.status();
      return std::unique_ptr<Controller>(new AliceController(*config, e.B(), e.sigma()));
    }
    case v1::AlgorithmSpec::kOptimal:
      return std::unique_ptr<Controller>(new OptimalController(e.dynamics_of(algorithm)));
    case v1::AlgorithmSpec::kNominal:
      return MakeNominalController(e, algorithm);
    case v1::AlgorithmSpec::kOfu:
      return MakeOfuController(e, algorithm);
    case v1::AlgorithmSpec::kTs:
      return MakeTsController(e, algorithm);
    case v1::AlgorithmSpec::kSlsFir:
      return MakeSlsFirController(e, algorithm);
    case v1::AlgorithmSpec::kSlsCl:
      return MakeSlsClController(e, algorithm);
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(field, ": no algorithm parameters (one of: alice, optimal, nominal, ofu, ts, sls_fir, sls_cl)"));
  }
}

}  // namespace alicebench
