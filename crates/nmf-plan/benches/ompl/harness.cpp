// OMPL's RRTConnect (+ PathSimplifier::reduceVertices) on nmf-plan's queries, in nmf's
// scene and metric: the state is the gripper's pose in SE(3); the distance, the uniform
// sampler and the validity check call back into nmf-plan (`benches/ompl.rs`), and the
// space's extent and motion-check spacing are nmf's, so both planners check the same
// points of an edge. OMPL's own SE(3) interpolation (lerp of the position, slerp of the
// rotation) is nalgebra's `lerp_slerp`, nmf's edge.
//
// Built by build.rs only with the `ompl` feature (Debian: libompl-dev, OMPL 1.5.2).

#include <ompl/base/ProblemDefinition.h>
#include <ompl/base/SpaceInformation.h>
#include <ompl/base/spaces/SE3StateSpace.h>
#include <ompl/geometric/PathGeometric.h>
#include <ompl/geometric/PathSimplifier.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/util/Console.h>
#include <ompl/util/RandomNumbers.h>

#include <chrono>
#include <cmath>
#include <cstddef>
#include <memory>

namespace ob = ompl::base;
namespace og = ompl::geometric;

extern "C" {
// A pose is [x, y, z, qx, qy, qz, qw] (the gripper frame in the world).
typedef bool (*nmf_valid_fn)(void *ctx, const double *pose);
typedef double (*nmf_distance_fn)(void *ctx, const double *a, const double *b);
typedef void (*nmf_sample_fn)(void *ctx, double *pose);
}

namespace {

struct Callbacks {
    void *ctx;
    nmf_valid_fn valid;
    nmf_distance_fn distance;
    nmf_sample_fn sample;
};

void to_array(const ob::State *s, double *out) {
    const auto *p = s->as<ob::SE3StateSpace::StateType>();
    const auto &r = p->rotation();
    out[0] = p->getX();
    out[1] = p->getY();
    out[2] = p->getZ();
    out[3] = r.x;
    out[4] = r.y;
    out[5] = r.z;
    out[6] = r.w;
}

void from_array(const double *in, ob::State *s) {
    auto *p = s->as<ob::SE3StateSpace::StateType>();
    p->setXYZ(in[0], in[1], in[2]);
    auto &r = p->rotation();
    r.x = in[3];
    r.y = in[4];
    r.z = in[5];
    r.w = in[6];
}

// SE(3) under nmf's keypoint metric, with nmf's extent and motion-check spacing.
class NmfSpace : public ob::SE3StateSpace {
public:
    NmfSpace(Callbacks cb, double extent, double spacing)
        : cb_(cb), extent_(extent), spacing_(spacing) {}

    double distance(const ob::State *a, const ob::State *b) const override {
        double x[7], y[7];
        to_array(a, x);
        to_array(b, y);
        return cb_.distance(cb_.ctx, x, y);
    }

    double getMaximumExtent() const override { return extent_; }

    unsigned int validSegmentCount(const ob::State *a, const ob::State *b) const override {
        return static_cast<unsigned int>(std::fmax(1.0, std::ceil(distance(a, b) / spacing_)));
    }

    ob::StateSamplerPtr allocDefaultStateSampler() const override;

    Callbacks cb_;

private:
    double extent_;
    double spacing_;
};

// nmf's uniform pose: the TCP uniform in the bounds, a uniform rotation.
class NmfSampler : public ob::StateSampler {
public:
    explicit NmfSampler(const NmfSpace *space) : ob::StateSampler(space), space_(space) {}

    void sampleUniform(ob::State *s) override {
        double p[7];
        space_->cb_.sample(space_->cb_.ctx, p);
        from_array(p, s);
    }

    void sampleUniformNear(ob::State *s, const ob::State *, double) override { sampleUniform(s); }

    void sampleGaussian(ob::State *s, const ob::State *, double) override { sampleUniform(s); }

private:
    const NmfSpace *space_;
};

ob::StateSamplerPtr NmfSpace::allocDefaultStateSampler() const {
    return std::make_shared<NmfSampler>(this);
}

class NmfValidity : public ob::StateValidityChecker {
public:
    NmfValidity(const ob::SpaceInformationPtr &si, Callbacks cb) : ob::StateValidityChecker(si), cb_(cb) {}

    bool isValid(const ob::State *s) const override {
        double p[7];
        to_array(s, p);
        return cb_.valid(cb_.ctx, p);
    }

private:
    Callbacks cb_;
};

}  // namespace

extern "C" {

void nmf_ompl_seed(unsigned long seed) {
    ompl::msg::setLogLevel(ompl::msg::LOG_NONE);
    ompl::RNG::setSeed(seed);
}

// Plans start -> goal with RRTConnect (range = range_fraction x extent) until solved or
// `timeout` seconds, then reduceVertices. Writes the path (at most `capacity` poses) to
// `path` and its pose count to `*waypoints`, the planning and simplifying seconds to
// `seconds[0..2]`; returns whether a path was found.
bool nmf_ompl_plan(const double *start, const double *goal, double extent, double range_fraction,
                   double spacing, double timeout, void *ctx, nmf_valid_fn valid,
                   nmf_distance_fn distance, nmf_sample_fn sample, double *path, size_t capacity,
                   size_t *waypoints, double *seconds) {
    const Callbacks cb{ctx, valid, distance, sample};
    auto space = std::make_shared<NmfSpace>(cb, extent, spacing);
    // Bounds the sampler never reaches: nmf's validity check holds the TCP bounds.
    ob::RealVectorBounds bounds(3);
    bounds.setLow(-100.0);
    bounds.setHigh(100.0);
    space->setBounds(bounds);
    auto si = std::make_shared<ob::SpaceInformation>(space);
    si->setStateValidityChecker(std::make_shared<NmfValidity>(si, cb));
    si->setup();

    ob::ScopedState<> s(space), g(space);
    from_array(start, s.get());
    from_array(goal, g.get());
    auto pdef = std::make_shared<ob::ProblemDefinition>(si);
    pdef->setStartAndGoalStates(s, g);
    auto planner = std::make_shared<og::RRTConnect>(si);
    planner->setRange(range_fraction * extent);
    planner->setProblemDefinition(pdef);
    planner->setup();

    const auto t0 = std::chrono::steady_clock::now();
    const ob::PlannerStatus status = planner->solve(ob::timedPlannerTerminationCondition(timeout));
    const auto t1 = std::chrono::steady_clock::now();
    seconds[0] = std::chrono::duration<double>(t1 - t0).count();
    seconds[1] = 0.0;
    *waypoints = 0;
    if (status != ob::PlannerStatus::EXACT_SOLUTION) {
        return false;
    }
    auto &p = *pdef->getSolutionPath()->as<og::PathGeometric>();
    og::PathSimplifier simplifier(si);
    simplifier.reduceVertices(p);
    seconds[1] = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
    const size_t n = p.getStateCount() < capacity ? p.getStateCount() : capacity;
    for (size_t i = 0; i < n; ++i) {
        to_array(p.getState(i), path + 7 * i);
    }
    *waypoints = n;
    return true;
}
}
