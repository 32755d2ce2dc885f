/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkUltrasoundSimulationKernelInternal_h
#define itkUltrasoundSimulationKernelInternal_h

// The ultrasound kernel's private parts shared by its source files (not
// installed): the moment lanes and row arguments of the AVX2 paths and their
// entry points, defined in itkUltrasoundSimulationKernelAVX2.cxx.
#include "itkUltrasoundSimulationKernel.h"

#if defined(__x86_64__) && (defined(__GNUC__) || defined(__clang__))
#  define SPINEREG_US_AVX2 1
#endif

namespace itk
{
namespace spinereg
{
namespace ultrasound_kernel
{
/** Prefetches the four CT rows (y, y + 1) x (z, z + 1) of the cell at q. */
inline void
PrefetchCell(const float * q, long s1, long s2)
{
#if defined(__GNUC__) || defined(__clang__)
  __builtin_prefetch(q);
  __builtin_prefetch(q + s1);
  __builtin_prefetch(q + s2);
  __builtin_prefetch(q + s1 + s2);
#else
  (void)q;
  (void)s1;
  (void)s2;
#endif
}

/** Moments of the AVX2 march blocks: 4 double lanes per sum, each lane
 * summed in a fixed order, added to an LC2Moments (AddTo) once per marched
 * column of rows. Counts are exact. */
struct LC2MomentLanes
{
  enum
  {
    Sp,
    SR,
    Spp,
    SpR,
    SRR,
    SU,
    SUp,
    SUR,
    SUU,
    OccSU,
    OccSUU,
    BoneSU,
    BoneSUU,
    NumberOfSums
  };
  alignas(32) double S[NumberOfSums][4] = {};
  double N{ 0 }, OccN{ 0 }, BoneN{ 0 };

  void
  AddTo(LC2Moments & m) const
  {
    auto       sum = [this](int k) { return (S[k][0] + S[k][1]) + (S[k][2] + S[k][3]); };
    LC2Moments l;
    l.N = N;
    l.Sp = sum(Sp);
    l.SR = sum(SR);
    l.Spp = sum(Spp);
    l.SpR = sum(SpR);
    l.SRR = sum(SRR);
    l.SU = sum(SU);
    l.SUp = sum(SUp);
    l.SUR = sum(SUR);
    l.SUU = sum(SUU);
    l.OccN = OccN;
    l.OccSU = sum(OccSU);
    l.OccSUU = sum(OccSUU);
    l.BoneN = BoneN;
    l.BoneSU = sum(BoneSU);
    l.BoneSUU = sum(BoneSUU);
    m += l;
  }
};

#ifdef SPINEREG_US_AVX2
/** One row of the affine resampling: continuous CT index c(i0) = cs + d i0
 * (double, rounded to float as the scalar loop does) for i0 in [lo, hi). */
struct ResampleRowArgs
{
  const float *   CT;
  long            Stride1, Stride2;
  const float *   Hi;   // n - 1 per axis
  const long *    Cell; // n - 2 per axis
  const long *    Strides;
  double          Start[3];
  double          Step[3];
  float *         HU;
  unsigned char * Overlap;
};

/** One marched row along grid axis 0 (beam along axis 1 or 2, linear probe,
 * upstream = the same voxel of the previous slice). Pointers are offset to
 * the row: voxel ja is HU[ja], its beam state I[ja], O[ja]. */
struct MarchRowArgs
{
  const float *         HU;
  const unsigned char * Overlap;
  const unsigned char * Interior;
  const float *         Ultrasound; // null: no moments
  float *               Reflection; // outputs, each may be null
  float *               Mapped;
  unsigned char *       Label;
  const float *         IPrev;
  const float *         OPrev;
  float *               ICur;
  float *               OCur;
  long                  Stride1, Stride2, StrideK; // grid strides of axes 1, 2 and the sweep axis
  bool                  FirstSlice;
  // Oblique beam (not Aligned): the beam arriving at voxel ja is the bilinear
  // sample of the previous slice at (ja + UpA + wa, row b0 + wb), rows b0 and
  // b0 + 1 at IUp0/IUp1 (OUp0/OUp1), weights W00 = (1 - wb)(1 - wa), W01 =
  // (1 - wb) wa, W10 = wb (1 - wa), W11 = wb wa, summed in that order as the
  // scalar code does. Blocks only where that sample lies in the grid: ja in [VecLo, VecHi).
  bool          Aligned;
  long          UpA;
  const float * IUp0;
  const float * IUp1;
  const float * OUp0;
  const float * OUp1;
  float         W00, W01, W10, W11;
  long          VecLo, VecHi;
  bool          DiagonalG;
  float         G[9];
  float         Beam[3];
  float         Tau2, MuOffset, LogA, LogNorm, PScale, POffset;
};

/** The AVX2 resampling of [lo, hi) of one row (bit for bit the scalar loop's values). */
void
ResampleRowAVX2(const ResampleRowArgs & a, long lo, long hi);

/** Marches the interior voxels [ja, end) of a row in AVX2 blocks of 8 (the
 * last one masked); the blocks' moments go to `acc`. */
void
MarchInteriorRunAVX2(const MarchRowArgs & a, long ja, long end, LC2MomentLanes & acc);
#endif
} // namespace ultrasound_kernel
} // namespace spinereg
} // namespace itk

#endif
