/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkUltrasoundSimulationKernel.h"
#include "itkUltrasoundSimulationKernelInternal.h"

#include "itkSpineRegNumerics.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <type_traits>

namespace itk
{
namespace spinereg
{
using namespace ultrasound_kernel;

namespace
{
#ifdef SPINEREG_US_AVX2
/** Marches [ja, end) of a row whose voxels are interior in runs: AVX2 blocks of
 * 8 (the last one of a run masked), the scalar `voxel` for every voxel that is
 * not interior (the mask's edge, the grid's). The blocks' moments go to `acc`. */
template <typename TScalarVoxel>
__attribute__((target("avx2"))) void
MarchRowAVX2(const MarchRowArgs & a, long ja, long end, LC2MomentLanes & acc, TScalarVoxel && voxel)
{
  const long vecLo = a.VecLo, vecHi = std::min(end, a.VecHi);
  for (; ja < end && ja < vecLo; ++ja)
  {
    voxel(ja);
  }
  while (ja < end)
  {
    // The run of interior voxels from ja.
    long run = ja;
    for (std::uint64_t w; run + 8 <= vecHi; run += 8)
    {
      std::memcpy(&w, a.Interior + run, 8);
      if (w != 0x0101010101010101ULL) // the flags are 0 or 1
      {
        break;
      }
    }
    while (run < vecHi && a.Interior[run])
    {
      ++run;
    }
    if (ja < run)
    {
      MarchInteriorRunAVX2(a, ja, run, acc);
      ja = run;
    }
    for (; ja < end && (ja >= vecHi || !a.Interior[ja]); ++ja)
    {
      voxel(ja);
    }
  }
}
#endif
} // namespace

void
UltrasoundSimulationKernel::March(const float *         hu,
                                  const unsigned char * ov,
                                  float *               reflection,
                                  float *               mapped,
                                  unsigned char *       label,
                                  const float *         ultrasound,
                                  LC2Moments *          moments)
{

  const long     n[3] = { static_cast<long>(m_Size[0]), static_cast<long>(m_Size[1]), static_cast<long>(m_Size[2]) };
  const long     st[3] = { 1, n[0], n[0] * n[1] };
  const unsigned k = m_SweepAxis;
  const unsigned a = (k == 0) ? 1 : 0;
  const unsigned b = (k == 2) ? 1 : 2;
  const long     na = n[a], nb = n[b], nk = n[k];
  const bool     fan = m_Probe.Type == UltrasoundProbeGeometry::ProbeType::Curvilinear;

  Vector<double, 3> beam = m_Probe.BeamDirection;
  beam /= Norm3(beam);
  double dIlin[3];
  Mat3Vec(m_PhysicalToIndex, beam.GetDataPointer(), dIlin);
  // Linear probe: the upstream point is a fixed lateral offset in the previous slice.
  const double linDa = -dIlin[a] / std::abs(dIlin[k]);
  const double linDb = -dIlin[b] / std::abs(dIlin[k]);

  const double          tau = m_Parameters.BoneGradientThreshold;
  const double          tau2 = tau * tau;
  const double          muOffset = m_Parameters.MuOffset;
  const float           logA = static_cast<float>(m_Parameters.LogCompression);
  const float           logNorm = 1.0f / std::log1p(logA);
  const float           pScale = static_cast<float>(m_Parameters.MappedCTScale);
  const float           pOffset = static_cast<float>(m_Parameters.MappedCTOffset);
  const double *        G = m_GradientMatrix;
  const double *        M = m_IndexToPhysical;
  const double *        Minv = m_PhysicalToIndex;
  const auto            org = m_Origin;
  const auto            apex = m_Probe.Apex;
  const unsigned char * mask = m_Mask.data();
  const unsigned char * interior = m_Interior.data();
  const bool            wantMoments = ultrasound && moments;
  const bool            simdMarch = m_UseSIMD && SIMDAvailable();
  const long            sweepSign = m_SweepSign;
  if (wantMoments)
  {
    std::fill(m_RowMoments.begin(), m_RowMoments.end(), LC2Moments());
  }

  // Float constants of the hot loop.
  const float Gf[9] = { float(G[0]), float(G[1]), float(G[2]), float(G[3]), float(G[4]),
                        float(G[5]), float(G[6]), float(G[7]), float(G[8]) };
  const bool  diagonalG =
    Gf[1] == 0.0f && Gf[2] == 0.0f && Gf[3] == 0.0f && Gf[5] == 0.0f && Gf[6] == 0.0f && Gf[7] == 0.0f;
  const float tau2f = static_cast<float>(tau2);
  const float muOff = static_cast<float>(muOffset);
  // Upstream weights of a linear probe (constant lateral offset in the previous slice).
  const double linFa = std::floor(linDa), linFb = std::floor(linDb);
  const long   linA0 = static_cast<long>(linFa), linB0 = static_cast<long>(linFb);
  const float  linWa = static_cast<float>(linDa - linFa), linWb = static_cast<float>(linDb - linFb);

  // One row (fixed jb) of slice ks: upstream values from Iprev/Oprev, results to Icur/Ocur
  // (the same arrays for scan lines along a grid axis, which are independent).
  // `aligned`: the upstream voxel is the same (ja, jb) of the previous slice.
  // Compile-time sweep axis K, `Aligned`, `Fan` and `Outputs` (any output
  // image requested): the voxel loop indexes fixed axes and keeps its values
  // in registers.
  auto processRow = [&](auto             K,
                        auto             Aligned,
                        auto             Fan,
                        auto             Outputs,
                        long             ks,
                        bool             firstSlice,
                        long             jb,
                        const float *    Iprev,
                        const float *    Oprev,
                        float *          Icur,
                        float *          Ocur,
                        LC2Moments &     localOut,
                        LC2MomentLanes & lanes) {
    // Locals for everything the voxel loop reads: captured by reference, the
    // values would be reloaded after every store through a float or byte
    // pointer (which may alias them); the moments too stay in registers.
    LC2Moments            local = localOut;
    constexpr unsigned    rk = decltype(K)::value;
    constexpr unsigned    ra = (rk == 0) ? 1 : 0;
    constexpr unsigned    rb = (rk == 2) ? 1 : 2;
    constexpr bool        aligned = decltype(Aligned)::value;
    constexpr bool        outputs = decltype(Outputs)::value;
    const long            lSt[3] = { st[0], st[1], st[2] };
    const long            lNa = na, lNb = nb, lNk = nk;
    constexpr bool        lFan = decltype(Fan)::value;
    const float           lGf[9] = { Gf[0], Gf[1], Gf[2], Gf[3], Gf[4], Gf[5], Gf[6], Gf[7], Gf[8] };
    const float           lTau2 = tau2f, lMuOff = muOff, lLogA = logA, lLogNorm = logNorm;
    const float           lPScale = pScale, lPOffset = pOffset;
    const float *         lHu = hu;
    const unsigned char * lOv = ov;
    const unsigned char * lMask = mask;
    const unsigned char * lInterior = interior;
    float *               lReflection = outputs ? reflection : nullptr;
    float *               lMapped = outputs ? mapped : nullptr;
    unsigned char *       lLabel = outputs ? label : nullptr;
    const float *         lUltrasound = ultrasound;
    const bool            lWantMoments = wantMoments;
    const long            lLinA0 = linA0, lLinB0 = linB0;
    const float           lLinWa = linWa, lLinWb = linWb;
    const bool            lDiagonalG = diagonalG;
    const float lBeam[3] = { static_cast<float>(beam[0]), static_cast<float>(beam[1]), static_cast<float>(beam[2]) };
    // Bilinear upstream sample at lateral position (a0 + wa, b0 + wb); outside the grid = fresh beam.
    auto upstream = [&](long a0, float wa, long b0, float wb, float & I, float & O) {
      float sI = 0.0f, sO = 0.0f;
      for (int eb = 0; eb < 2; ++eb)
      {
        const float w_b = eb ? wb : 1.0f - wb;
        if (w_b == 0.0f)
          continue;
        const long bb = b0 + eb;
        for (int ea = 0; ea < 2; ++ea)
        {
          const float w = w_b * (ea ? wa : 1.0f - wa);
          if (w == 0.0f)
            continue;
          const long aa = a0 + ea;
          if (aa < 0 || aa >= lNa || bb < 0 || bb >= lNb)
          {
            sI += w;
          }
          else
          {
            sI += w * Iprev[aa + lNa * bb];
            sO += w * Oprev[aa + lNa * bb];
          }
        }
      }
      I = sI;
      O = sO;
    };
    long idx[3];
    idx[rk] = ks;
    idx[rb] = jb;
    idx[ra] = 0;
    const long base = idx[0] + lSt[1] * idx[1] + lSt[2] * idx[2];
    const long sa = lSt[ra];
    // Neighbours along k and b that exist in the grid (whether they are in the mask is checked per voxel).
    const long kMinus0 = ks > 0 ? lSt[rk] : 0, kPlus0 = ks < lNk - 1 ? lSt[rk] : 0;
    const long bMinus0 = jb > 0 ? lSt[rb] : 0, bPlus0 = jb < lNb - 1 ? lSt[rb] : 0;
    // Outside the mask: a fresh beam, empty outputs.
    auto outside = [&](long ja0, long ja1) {
      std::fill(Icur + ja0 + lNa * jb, Icur + ja1 + lNa * jb, 1.0f);
      std::fill(Ocur + ja0 + lNa * jb, Ocur + ja1 + lNa * jb, 0.0f);
      for (long ja = ja0; ja < ja1 && (lReflection || lMapped || lLabel); ++ja)
      {
        const long v = base + ja * sa;
        if (lReflection)
          lReflection[v] = 0.0f;
        if (lMapped)
          lMapped[v] = 0.0f;
        if (lLabel)
          lLabel[v] = UltrasoundOutside;
      }
    };
    const long spanLo = m_SpanLo[ks + lNk * jb], spanHi = m_SpanHi[ks + lNk * jb];
    if constexpr (ra == 0)
    {
      // The rows one work item marches lie a slice (along the beam) or a row
      // (oblique: rows of one slice) apart, too far for the hardware
      // prefetcher: prefetch what the next row reads and this one did not.
      const long nextK = ks + (aligned ? sweepSign : 0), nextB = jb + (aligned ? 0 : 1);
      if (nextK >= 0 && nextK < lNk && nextB < lNb)
      {
        const long next = aligned ? sweepSign * lSt[rk] : lSt[rb];
        // Only addresses inside the grid's buffers (a pointer past them would
        // be undefined behaviour even though a prefetch never faults).
        const long nv = static_cast<long>(m_NumberOfVoxels);
        auto       fetch = [nv](const auto * buffer, long i) {
          if (i >= 0 && i < nv)
          {
            __builtin_prefetch(buffer + i);
          }
        };
        for (long ja = spanLo; ja < spanHi; ja += 16)
        {
          const long v = base + ja + next;
          fetch(lHu, v + next);
          if (!aligned)
          {
            fetch(lHu, v + lSt[rk]);
            fetch(lHu, v - lSt[rk]);
          }
          if (lWantMoments)
          {
            fetch(lUltrasound, v);
          }
          if (((ja - spanLo) & 63) == 0)
          {
            fetch(lOv, v);
            fetch(lInterior, v);
            fetch(lMask, v);
          }
        }
      }
    }
    outside(0, spanLo);
    outside(spanHi, lNa);
    // One voxel of the row (the scalar code; the AVX2 blocks below do the same).
    auto voxel = [&](long ja) {
      const long v = base + ja * sa;
      const long li = ja + lNa * jb;
      if (!lMask[v])
      {
        outside(ja, ja + 1);
        return;
      }
      // Beam direction here (physical) and the beam arriving from upstream.
      float d0, d1, d2, Iup = 1.0f, Oup = 0.0f;
      if (firstSlice)
      {
        Iup = 1.0f;
        Oup = 0.0f;
      }
      else if (aligned)
      {
        Iup = Iprev[li];
        Oup = Oprev[li];
      }
      if (lFan)
      {
        idx[ra] = ja;
        double x[3], dphys[3];
        for (int r = 0; r < 3; ++r)
        {
          x[r] = org[r] + M[3 * r] * idx[0] + M[3 * r + 1] * idx[1] + M[3 * r + 2] * idx[2] - apex[r];
        }
        const double len = std::sqrt(x[0] * x[0] + x[1] * x[1] + x[2] * x[2]);
        const double il = len > 0.0 ? 1.0 / len : 0.0;
        for (int r = 0; r < 3; ++r)
        {
          dphys[r] = x[r] * il;
        }
        d0 = static_cast<float>(dphys[0]);
        d1 = static_cast<float>(dphys[1]);
        d2 = static_cast<float>(dphys[2]);
        if (!firstSlice)
        {
          double dI[3];
          Mat3Vec(Minv, dphys, dI);
          const double dk = dI[rk] * m_SweepSign;
          if (dk > 1e-6)
          {
            const double ua = ja - dI[ra] / dk, ub = jb - dI[rb] / dk;
            const double fa = std::floor(ua), fb = std::floor(ub);
            upstream(static_cast<long>(fa),
                     static_cast<float>(ua - fa),
                     static_cast<long>(fb),
                     static_cast<float>(ub - fb),
                     Iup,
                     Oup);
          }
          else
          {
            Iup = 1.0f; // the beam does not advance through this slice: treat as fresh
            Oup = 0.0f;
          }
        }
      }
      else
      {
        d0 = lBeam[0];
        d1 = lBeam[1];
        d2 = lBeam[2];
        if (!firstSlice && !aligned)
        {
          upstream(ja + lLinA0, lLinWa, jb + lLinB0, lLinWb, Iup, Oup);
        }
      }

      const float   huv = lHu[v];
      float         R = 0.0f, I = 0.0f, O = 0.0f;
      unsigned char cls;
      if (Oup >= 0.5f || !(Iup > 1e-6f))
      {
        // Occluded: nothing of the gradient is needed.
        cls = UltrasoundOccluded;
        O = 1.0f;
      }
      else
      {
        // Index-space gradient: central differences over neighbours inside the field of
        // view (mask), one-sided where a neighbour is outside it or outside the grid, so
        // that what lies outside the field of view (air above the skin, say) never makes
        // an interface.
        auto diff = [&](long minus, long plus) {
          minus = (minus && lMask[v - minus]) ? minus : 0;
          plus = (plus && lMask[v + plus]) ? plus : 0;
          const float scale = (minus && plus) ? 0.5f : ((minus || plus) ? 1.0f : 0.0f);
          return (lHu[v + plus] - lHu[v - minus]) * scale;
        };
        float gI[3];
        if (lInterior[v])
        {
          // All six neighbours in the grid and the mask: plain central differences.
          gI[ra] = (lHu[v + sa] - lHu[v - sa]) * 0.5f;
          gI[rb] = (lHu[v + lSt[rb]] - lHu[v - lSt[rb]]) * 0.5f;
          gI[rk] = (lHu[v + lSt[rk]] - lHu[v - lSt[rk]]) * 0.5f;
        }
        else
        {
          gI[ra] = diff(ja > 0 ? sa : 0, ja < lNa - 1 ? sa : 0);
          gI[rb] = diff(bMinus0, bPlus0);
          gI[rk] = diff(kMinus0, kPlus0);
        }
        // Physical gradient (a diagonal matrix, an axis-aligned grid, skips the zero terms: same values).
        const float g0 = lDiagonalG ? lGf[0] * gI[0] : lGf[0] * gI[0] + lGf[1] * gI[1] + lGf[2] * gI[2];
        const float g1 = lDiagonalG ? lGf[4] * gI[1] : lGf[3] * gI[0] + lGf[4] * gI[1] + lGf[5] * gI[2];
        const float g2c = lDiagonalG ? lGf[8] * gI[2] : lGf[6] * gI[0] + lGf[7] * gI[1] + lGf[8] * gI[2];
        const float g2 = g0 * g0 + g1 * g1 + g2c * g2c;
        const float mu = std::max(1.0f, huv + lMuOff);
        // Where along the scan line a steep edge is a bone interface: on its bone
        // side, i.e. where the second difference along the line is <= 0 (at or
        // past the edge's midpoint). Central differences exceed tau one voxel
        // before a step already (in the soft tissue); the bright surface of a
        // real (and of the phantom's) ultrasound lies at the bone's first voxel.
        // A voxel that would transmit nothing ((|g| / 2 mu)^2 >= 1) reflects
        // fully wherever it lies.
        auto onBoneSide = [&]() {
          const long  up = (kMinus0 && lMask[v - kMinus0]) ? kMinus0 : 0;
          const long  down = (kPlus0 && lMask[v + kPlus0]) ? kPlus0 : 0;
          const float h0 = lHu[v - up], h1 = lHu[v + down];
          return h0 + h1 <= 2.0f * huv;
        };
        if (g2 >= lTau2 && (g2 * 0.25f >= mu * mu || onBoneSide()))
        {
          cls = UltrasoundBoneInterface;
          R = Iup;
          O = 1.0f;
        }
        else
        {
          cls = UltrasoundNormal;
          const float inv4mu2 = 0.25f / (mu * mu);
          const float q = g2 * inv4mu2; // (|g| / 2 mu)^2
          const float dg = d0 * g0 + d1 * g1 + d2 * g2c;
          if (dg > 0.0f)
          {
            R = Iup * std::min(1.0f, dg * std::sqrt(g2) * inv4mu2);
          }
          I = Iup * std::min(1.0f, std::max(0.0f, 1.0f - q));
        }
      }
      Icur[li] = I;
      Ocur[li] = O;
      // log(1 + a R) / log(1 + a): a short series where a R is small (|error| < 3e-9).
      const float x = lLogA * R;
      const float Rl = (x < 0.01f ? x * (1.0f - x * (0.5f - x * (1.0f / 3.0f))) : std::log1p(x)) * lLogNorm;
      const float p = lPScale * huv + lPOffset;
      const bool  overlap = lOv[v] != 0;
      if (lReflection)
        lReflection[v] = Rl;
      if (lMapped)
        lMapped[v] = p;
      if (lLabel)
        lLabel[v] = overlap ? cls : static_cast<unsigned char>(UltrasoundOutside);
      if (lWantMoments && overlap)
      {
        const double u = lUltrasound[v];
        if (cls == UltrasoundNormal)
          local.AddFit(p, Rl, u);
        else if (cls == UltrasoundOccluded)
          local.AddOccluded(u);
        else
          local.AddBone(u);
      }
    };
#ifdef SPINEREG_US_AVX2
    if constexpr (ra == 0 && !lFan)
    {
      // The oblique beam's upstream rows (scalar rows where a needed one is
      // outside the grid).
      const long b0 = jb + lLinB0, b1 = lLinWb != 0.0f ? b0 + 1 : b0;
      if (simdMarch && (aligned || firstSlice || (b0 >= 0 && b1 < lNb)))
      {
        // Blocks of 8 interior voxels in AVX2; the scalar voxel for the voxels
        // at the mask's edge or the grid's.
        MarchRowArgs args;
        args.HU = lHu + base;
        args.Overlap = lOv + base;
        args.Interior = lInterior + base;
        args.Ultrasound = lWantMoments ? lUltrasound + base : nullptr;
        args.Reflection = lReflection ? lReflection + base : nullptr;
        args.Mapped = lMapped ? lMapped + base : nullptr;
        args.Label = lLabel ? lLabel + base : nullptr;
        args.IPrev = Iprev + lNa * jb;
        args.OPrev = Oprev + lNa * jb;
        args.ICur = Icur + lNa * jb;
        args.OCur = Ocur + lNa * jb;
        args.Stride1 = lSt[1];
        args.Stride2 = lSt[2];
        args.StrideK = lSt[rk];
        args.FirstSlice = firstSlice;
        args.DiagonalG = lDiagonalG;
        std::copy(lGf, lGf + 9, args.G);
        std::copy(lBeam, lBeam + 3, args.Beam);
        args.Tau2 = lTau2;
        args.MuOffset = lMuOff;
        args.LogA = lLogA;
        args.LogNorm = lLogNorm;
        args.PScale = lPScale;
        args.POffset = lPOffset;
        args.Aligned = aligned;
        args.VecLo = 0;
        args.VecHi = lNa;
        if (!aligned && !firstSlice)
        {
          // The weights as the scalar upstream() forms them.
          const float wb0 = 1.0f - lLinWb, wb1 = lLinWb, wa0 = 1.0f - lLinWa, wa1 = lLinWa;
          args.UpA = lLinA0;
          args.IUp0 = Iprev + lNa * b0;
          args.IUp1 = Iprev + lNa * b1;
          args.OUp0 = Oprev + lNa * b0;
          args.OUp1 = Oprev + lNa * b1;
          args.W00 = wb0 * wa0;
          args.W01 = wb0 * wa1;
          args.W10 = wb1 * wa0;
          args.W11 = wb1 * wa1;
          // ja + UpA and ja + UpA + 1 inside [0, na).
          args.VecLo = std::max(0L, -lLinA0);
          args.VecHi = lNa - 1 - lLinA0;
        }
        MarchRowAVX2(args, spanLo, spanHi, lanes, voxel);
        localOut = local;
        return;
      }
    }
#endif
    for (long ja = spanLo; ja < spanHi; ++ja)
    {
      voxel(ja);
    }
    localOut = local;
  };

  // processRow for the run-time sweep axis, probe and outputs.
  const bool anyOutput = reflection || mapped || label;
  auto       runRow = [&](auto             aligned,
                    long             ks,
                    bool             firstSlice,
                    long             jb,
                    const float *    Iprev,
                    const float *    Oprev,
                    float *          Icur,
                    float *          Ocur,
                    LC2Moments &     local,
                    LC2MomentLanes & lanes) {
    auto withAxis = [&](auto K) {
      auto withFan = [&](auto F) {
        if (anyOutput)
          processRow(K, aligned, F, std::true_type(), ks, firstSlice, jb, Iprev, Oprev, Icur, Ocur, local, lanes);
        else
          processRow(K, aligned, F, std::false_type(), ks, firstSlice, jb, Iprev, Oprev, Icur, Ocur, local, lanes);
      };
      if (fan)
        withFan(std::true_type());
      else
        withFan(std::false_type());
    };
    if (k == 0)
      withAxis(std::integral_constant<unsigned, 0>());
    else if (k == 1)
      withAxis(std::integral_constant<unsigned, 1>());
    else
      withAxis(std::integral_constant<unsigned, 2>());
  };

  const bool independentLines = !fan && std::abs(linDa) < 1e-12 && std::abs(linDb) < 1e-12;
  if (independentLines)
  {
    // Beam along a grid axis: every scan line on its own, one parallel pass.
    std::fill(m_ICur.begin(), m_ICur.end(), 1.0f);
    std::fill(m_OCur.begin(), m_OCur.end(), 0.0f);
    float * I = m_ICur.data();
    float * O = m_OCur.data();
    m_Threader->ParallelizeArray(
      0,
      static_cast<SizeValueType>(nb),
      [&](SizeValueType jbu) {
        const long     jb = static_cast<long>(jbu);
        LC2Moments     local;
        LC2MomentLanes lanes;
        for (long s = 0; s < nk; ++s)
        {
          const long ks = m_SweepSign > 0 ? s : nk - 1 - s;
          runRow(std::true_type(), ks, s == 0, jb, I, O, I, O, local, lanes);
        }
        if (wantMoments)
        {
          lanes.AddTo(local);
          m_RowMoments[jb] += local;
        }
      },
      nullptr);
  }
  else
  {
    // Oblique beam or fan: slice by slice, rows of a slice in parallel.
    for (long s = 0; s < nk; ++s)
    {
      const long    ks = m_SweepSign > 0 ? s : nk - 1 - s;
      const float * Iprev = m_IPrev.data();
      const float * Oprev = m_OPrev.data();
      float *       Icur = m_ICur.data();
      float *       Ocur = m_OCur.data();
      m_Threader->ParallelizeArray(
        0,
        static_cast<SizeValueType>(nb),
        [&](SizeValueType jbu) {
          const long     jb = static_cast<long>(jbu);
          LC2Moments     local;
          LC2MomentLanes lanes;
          runRow(std::false_type(), ks, s == 0, jb, Iprev, Oprev, Icur, Ocur, local, lanes);
          if (wantMoments)
          {
            lanes.AddTo(local);
            m_RowMoments[jb] += local;
          }
        },
        nullptr);
      std::swap(m_IPrev, m_ICur);
      std::swap(m_OPrev, m_OCur);
    }
  }
  if (wantMoments)
  {
    LC2Moments total;
    for (const auto & m : m_RowMoments)
    {
      total += m;
    }
    *moments = total;
  }
}
} // namespace spinereg
} // namespace itk
