// Rigid-body dynamics per call: pinocchio's rnea, crba, aba, computeRNEADerivatives against our generated code
// (orchestrator/robot/codegen.py) and our generic chain (src_c/rigid/serial_chain.c) on the same robots.
// Driven by benchmarks/bench_dynamics.py (`make bench-dynamics`), which writes the URDFs of our chains, the
// generated code and this program's arguments; prints one JSON object per robot. Not a test.
//     dynamics_bench ROBOT.txt INDEX gx gy gz armature_1 ... armature_n
// ROBOT.txt: pinocchio's model of the URDF (buildModelFromUrdf, saveToText; the pin wheel ships no urdfdom headers).
// INDEX: the robot's entry in rigid_chain_codes[] (the generated file).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <pinocchio/algorithm/aba.hpp>
#include <pinocchio/algorithm/crba.hpp>
#include <pinocchio/algorithm/rnea-derivatives.hpp>
#include <pinocchio/algorithm/rnea.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

extern "C" {
#include "rigid/chain_code.h"
}

static volatile double sink;
static const int STATES = 64;

// Median over batches of the time per call [ns].
static double median_ns(const std::function<void(int)> &call, int calls_per_batch, int batches)
{
    std::vector<double> t;
    for (int b = 0; b < batches; b++) {
        auto t0 = std::chrono::steady_clock::now();
        for (int k = 0; k < calls_per_batch; k++) call(k % STATES);
        auto t1 = std::chrono::steady_clock::now();
        t.push_back(std::chrono::duration<double, std::nano>(t1 - t0).count() / calls_per_batch);
    }
    std::sort(t.begin(), t.end());
    return t[t.size() / 2];
}

int main(int argc, char **argv)
{
    if (argc < 6) {
        std::fprintf(stderr, "usage: %s ROBOT.txt INDEX gx gy gz armature...\n", argv[0]);
        return 2;
    }
    pinocchio::Model model;
    model.loadFromText(argv[1]);   // pinocchio's own URDF parser, run by bench_dynamics.py
    const RigidChainCode *code = rigid_chain_codes[std::atoi(argv[2])];
    const int n = model.nv;
    if (code == nullptr || code->model->n != n || argc != 6 + n) {
        std::fprintf(stderr, "%s: %d joints, generated model has %d\n", argv[1], n, code ? code->model->n : -1);
        return 2;
    }
    model.gravity.linear() << std::atof(argv[3]), std::atof(argv[4]), std::atof(argv[5]);
    for (int i = 0; i < n; i++) model.armature[i] = std::atof(argv[6 + i]);
    pinocchio::Data data(model);
    RigidModel generic = *code->model;
    generic.code = nullptr;

    std::mt19937 rng(7);
    std::uniform_real_distribution<double> u(-1.5, 1.5);
    std::vector<Eigen::VectorXd> q(STATES), v(STATES), a(STATES), tau(STATES);
    for (int s = 0; s < STATES; s++) {
        q[s].resize(n); v[s].resize(n); a[s].resize(n); tau[s].resize(n);
        for (int i = 0; i < n; i++) q[s][i] = u(rng), v[s][i] = u(rng), a[s][i] = 2 * u(rng), tau[s][i] = 10 * u(rng);
    }
    double out[RIGID_MAX_DOF * RIGID_MAX_DOF];
    RigidKinematics kin;
    // agreement on the first states (same robot, same numbers): relative differences
    double err_rnea = 0.0, err_aba = 0.0, err_crba = 0.0;
    for (int s = 0; s < 8; s++) {
        Eigen::VectorXd r = pinocchio::rnea(model, data, q[s], v[s], a[s]);
        code->kinematics(q[s].data(), &kin);
        code->rnea(&kin, v[s].data(), a[s].data(), out);
        for (int i = 0; i < n; i++) err_rnea = std::max(err_rnea, std::fabs(out[i] - r[i]) / (r.cwiseAbs().maxCoeff()));
        Eigen::VectorXd f = pinocchio::aba(model, data, q[s], v[s], tau[s]);
        code->kinematics(q[s].data(), &kin);
        code->aba(&kin, v[s].data(), tau[s].data(), out);
        for (int i = 0; i < n; i++) err_aba = std::max(err_aba, std::fabs(out[i] - f[i]) / (f.cwiseAbs().maxCoeff()));
        pinocchio::crba(model, data, q[s]);
        code->kinematics(q[s].data(), &kin);
        code->crba(&kin, out);
        for (int i = 0; i < n; i++)
            for (int j = i; j < n; j++)
                err_crba = std::max(err_crba, std::fabs(out[i * n + j] - data.M(i, j)) / data.M.cwiseAbs().maxCoeff());
    }
    const int calls = 2000, batches = 101;
    auto p_rnea = median_ns([&](int s) { sink = pinocchio::rnea(model, data, q[s], v[s], a[s])[0]; }, calls, batches);
    auto p_crba = median_ns([&](int s) { sink = pinocchio::crba(model, data, q[s])(0, 0); }, calls, batches);
    auto p_aba = median_ns([&](int s) { sink = pinocchio::aba(model, data, q[s], v[s], tau[s])[0]; }, calls, batches);
    auto p_drnea = median_ns([&](int s) {
        pinocchio::computeRNEADerivatives(model, data, q[s], v[s], a[s]);
        sink = data.dtau_dq(0, 0);
    }, calls / 4, batches);
    auto g_rnea = median_ns([&](int s) {
        code->kinematics(q[s].data(), &kin);   // the poses: part of the call, as in pinocchio's rnea
        code->rnea(&kin, v[s].data(), a[s].data(), out);
        sink = out[0];
    },
                            calls, batches);
    auto g_crba = median_ns([&](int s) {
        code->kinematics(q[s].data(), &kin);
        code->crba(&kin, out);
        sink = out[0];
    }, calls, batches);
    auto g_aba = median_ns([&](int s) {
        code->kinematics(q[s].data(), &kin);
        sink = code->aba(&kin, v[s].data(), tau[s].data(), out) + out[0];
    },
                           calls, batches);
    auto c_rnea = median_ns([&](int s) {
        rigid_inverse_dynamics(&generic, q[s].data(), v[s].data(), a[s].data(), 1, out);
        sink = out[0];
    }, calls, batches);
    auto c_crba = median_ns([&](int s) { rigid_mass_matrix(&generic, q[s].data(), out); sink = out[0]; }, calls, batches);
    auto c_aba = median_ns([&](int s) {
        sink = rigid_forward_dynamics(&generic, nullptr, q[s].data(), v[s].data(), tau[s].data(), out) + out[0];
    }, calls, batches);
    std::printf("{\"n\": %d, \"pinocchio\": {\"rnea\": %.1f, \"crba\": %.1f, \"aba\": %.1f, \"rnea_derivatives\": %.1f}, "
                "\"generated\": {\"rnea\": %.1f, \"crba\": %.1f, \"aba\": %.1f}, "
                "\"generic\": {\"rnea\": %.1f, \"crba\": %.1f, \"aba\": %.1f}, "
                "\"agreement\": {\"rnea\": %.1e, \"crba\": %.1e, \"aba\": %.1e}}\n",
                n, p_rnea, p_crba, p_aba, p_drnea, g_rnea, g_crba, g_aba, c_rnea, c_crba, c_aba, err_rnea, err_crba,
                err_aba);
    return 0;
}
