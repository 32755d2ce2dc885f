/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVolumeGradientRenderingFilter.h"
#include "itkMultiThreaderBase.h"

#include <algorithm>
#include <cmath>
#include <mutex>

namespace itk
{
namespace spinereg
{
namespace detail
{
namespace
{
/** CT index-space ray geometry of one view at one pose. */
struct RaySetup
{
  double         C0[3];    // continuous index of the source
  double         EI[3];    // d(index)/d(pixel i) of the ray direction
  double         EJ[3];    // d(index)/d(pixel j)
  double         E00[3];   // ray direction (index space) of pixel (0,0)
  double         Upper[3]; // n_d - 1
  long           N[3];
  unsigned int   NU{ 0 }, NV{ 0 };
  double         Step{ 1.0 };
  const double * Dummy{ nullptr };
  double         AU[3]; // A u spacing[0] (CT frame)
  double         AV[3];
  double         SrcW[3], OW[3], UW[3], VW[3]; // world geometry
};

template <typename TImage>
RaySetup
MakeRaySetup(const TImage * image, const XRayViewGeometry & view, const LinearTransformType * T, double stepMM)
{
  if (!(stepMM > 0.0) || !std::isfinite(stepMM))
  {
    itkGenericExceptionMacro(<< "ray step length must be positive, got " << stepMM);
  }
  view.Validate();
  RaySetup   r;
  const auto sz = image->GetLargestPossibleRegion().GetSize();
  for (unsigned d = 0; d < 3; ++d)
  {
    if (sz[d] < 2)
    {
      itkGenericExceptionMacro(<< "the volume needs at least 2 voxels along every axis (size " << sz << ")");
    }
    r.N[d] = static_cast<long>(sz[d]);
    r.Upper[d] = static_cast<double>(sz[d] - 1);
  }
  // Q = S^-1 D^-1 maps CT physical offsets to index offsets.
  const auto & D = image->GetDirection();
  const auto & sp = image->GetSpacing();
  const auto   Dinv = D.GetInverse();
  double       Q[3][3];
  for (unsigned i = 0; i < 3; ++i)
  {
    for (unsigned j = 0; j < 3; ++j)
    {
      Q[i][j] = Dinv(i, j) / sp[i];
    }
  }
  double A[3][3] = { { 1, 0, 0 }, { 0, 1, 0 }, { 0, 0, 1 } };
  double b[3] = { 0, 0, 0 };
  if (T)
  {
    const auto & M = T->GetMatrix();
    const auto & o = T->GetOffset();
    for (unsigned i = 0; i < 3; ++i)
    {
      for (unsigned j = 0; j < 3; ++j)
      {
        A[i][j] = M(i, j);
      }
      b[i] = o[i];
    }
  }
  const auto & org = image->GetOrigin();
  auto         toCT = [&](const double w[3], double out[3]) {
    for (unsigned i = 0; i < 3; ++i)
    {
      out[i] = A[i][0] * w[0] + A[i][1] * w[1] + A[i][2] * w[2] + b[i];
    }
  };
  auto rot = [&](const double w[3], double out[3]) {
    for (unsigned i = 0; i < 3; ++i)
    {
      out[i] = A[i][0] * w[0] + A[i][1] * w[1] + A[i][2] * w[2];
    }
  };
  auto toIndexVec = [&](const double p[3], double out[3]) {
    for (unsigned i = 0; i < 3; ++i)
    {
      out[i] = Q[i][0] * p[0] + Q[i][1] * p[1] + Q[i][2] * p[2];
    }
  };
  for (unsigned d = 0; d < 3; ++d)
  {
    r.SrcW[d] = view.GetSource()[d];
    r.OW[d] = view.GetDetectorOrigin()[d];
    r.UW[d] = view.GetDetectorU()[d] * view.GetSpacing()[0];
    r.VW[d] = view.GetDetectorV()[d] * view.GetSpacing()[1];
  }
  double sct[3], tmp[3];
  toCT(r.SrcW, sct);
  for (unsigned d = 0; d < 3; ++d)
  {
    tmp[d] = sct[d] - org[d];
  }
  toIndexVec(tmp, r.C0);
  double dir00[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    dir00[d] = r.OW[d] - r.SrcW[d];
  }
  double a[3];
  rot(dir00, a);
  toIndexVec(a, r.E00);
  rot(r.UW, r.AU);
  rot(r.VW, r.AV);
  toIndexVec(r.AU, r.EI);
  toIndexVec(r.AV, r.EJ);
  r.NU = view.GetSize()[0];
  r.NV = view.GetSize()[1];
  r.Step = stepMM;
  return r;
}

/** Index-space ray of pixel (i, j): c(lambda) = C0 + lambda e; world length
 * L = |d - s|; the lambda grid indices [k0, k1] inside the volume; false if
 * the ray misses it. */
/** Index-space ray of pixel (i, j): c(lambda) = C0 + lambda e; world length
 * L = |d - s|; the lambda grid indices [k0, k1] inside the index box
 * [lower, upper] (within the volume); false if the ray misses it. */
inline bool
PixelRayInBox(const RaySetup & r,
              unsigned         i,
              unsigned         j,
              const double     lower[3],
              const double     upper[3],
              double           e[3],
              double &         dlambda,
              long &           k0,
              long &           k1)
{
  double dw[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    e[d] = r.E00[d] + i * r.EI[d] + j * r.EJ[d];
    dw[d] = r.OW[d] + i * r.UW[d] + j * r.VW[d] - r.SrcW[d];
  }
  const double L = std::sqrt(dw[0] * dw[0] + dw[1] * dw[1] + dw[2] * dw[2]);
  dlambda = r.Step / L;
  double tmin = 0.0, tmax = 1.0;
  for (unsigned d = 0; d < 3; ++d)
  {
    if (std::abs(e[d]) < 1e-15)
    {
      if (r.C0[d] < lower[d] || r.C0[d] > upper[d])
      {
        return false;
      }
      continue;
    }
    double t0 = (lower[d] - r.C0[d]) / e[d];
    double t1 = (upper[d] - r.C0[d]) / e[d];
    if (t0 > t1)
    {
      std::swap(t0, t1);
    }
    tmin = std::max(tmin, t0);
    tmax = std::min(tmax, t1);
  }
  if (!(tmax > tmin))
  {
    return false;
  }
  k0 = static_cast<long>(std::ceil(tmin / dlambda));
  k1 = static_cast<long>(std::floor(tmax / dlambda));
  return k1 >= k0;
}

inline bool
PixelRay(const RaySetup & r, unsigned i, unsigned j, double e[3], double & dlambda, long & k0, long & k1)
{
  const double lower[3] = { 0.0, 0.0, 0.0 };
  return PixelRayInBox(r, i, j, lower, r.Upper, e, dlambda, k0, k1);
}

inline void
Floor3(const RaySetup & r, const double c[3], long i0[3], double f[3])
{
  for (unsigned d = 0; d < 3; ++d)
  {
    double cd = std::min(std::max(c[d], 0.0), r.Upper[d]);
    long   id = static_cast<long>(cd);
    if (id > r.N[d] - 2)
    {
      id = r.N[d] - 2;
    }
    i0[d] = id;
    f[d] = cd - static_cast<double>(id);
  }
}

template <typename TFunc>
void
ForEachRow(unsigned int nv, unsigned int workUnits, const TFunc & f)
{
  if (workUnits <= 1)
  {
    for (unsigned j = 0; j < nv; ++j)
    {
      f(j);
    }
    return;
  }
  auto mt = MultiThreaderBase::New();
  mt->SetNumberOfWorkUnits(workUnits);
  mt->ParallelizeArray(
    0, nv, [&](SizeValueType j) { f(static_cast<unsigned>(j)); }, nullptr);
}
} // namespace

SizeValueType
RenderGradientImages(const GradientVolume &      volume,
                     const XRayViewGeometry &    view,
                     const LinearTransformType * worldToCT,
                     double                      stepMM,
                     bool                        useOctree,
                     float *                     du,
                     float *                     dv,
                     unsigned int                workUnits,
                     const unsigned int *        pixels)
{
  const auto * gimg = volume.GradientImage.GetPointer();
  if (!gimg)
  {
    itkGenericExceptionMacro(<< "VGR needs the dense gradient image in the GradientVolume");
  }
  if (useOctree && !volume.Octree.IsBuilt())
  {
    itkGenericExceptionMacro(<< "VGR with octree skipping needs a built octree");
  }
  const RaySetup         r = MakeRaySetup(gimg, view, worldToCT, stepMM);
  const float *          g = reinterpret_cast<const float *>(gimg->GetBufferPointer());
  const long             sx = 3, sy = 3 * r.N[0], sz = 3 * r.N[0] * r.N[1];
  const GradientOctree & oct = volume.Octree;
  const long             baseBlock = useOctree ? static_cast<long>(oct.GetBaseBlockSize()) : 1;
  // The gradient image is zero outside the significant voxels: rays are clipped
  // to their index-space bounding box grown by one voxel (a trilinear sample
  // outside it is exactly zero), which leaves the samples on the lambda grid.
  // The octree holds that box (in voxels) already; else it comes from the
  // significant-voxel list.
  double              boxLo[3], boxHi[3];
  std::array<long, 3> nzLo, nzHi;
  if (oct.IsBuilt() && oct.GetNonZeroIndexBox(nzLo, nzHi))
  {
    for (unsigned a = 0; a < 3; ++a)
    {
      boxLo[a] = std::max(0.0, static_cast<double>(nzLo[a]) - 1.5);
      boxHi[a] = std::min(r.Upper[a], static_cast<double>(nzHi[a]) + 1.5);
    }
  }
  else
  {
    const auto & D = gimg->GetDirection();
    const auto & sp = gimg->GetSpacing();
    const auto & org = gimg->GetOrigin();
    const auto   Dinv = D.GetInverse();
    double       Q[3][3];
    for (unsigned a = 0; a < 3; ++a)
    {
      for (unsigned b = 0; b < 3; ++b)
      {
        Q[a][b] = Dinv(a, b) / sp[a];
      }
      boxLo[a] = 1e300;
      boxHi[a] = -1e300;
    }
    for (const auto & v : volume.Voxels)
    {
      const double x[3] = { v.Position[0] - org[0], v.Position[1] - org[1], v.Position[2] - org[2] };
      for (unsigned a = 0; a < 3; ++a)
      {
        const double c = Q[a][0] * x[0] + Q[a][1] * x[1] + Q[a][2] * x[2];
        boxLo[a] = std::min(boxLo[a], c);
        boxHi[a] = std::max(boxHi[a], c);
      }
    }
    for (unsigned a = 0; a < 3; ++a)
    {
      if (volume.Voxels.empty())
      {
        boxLo[a] = 0.0;
        boxHi[a] = r.Upper[a];
        continue;
      }
      boxLo[a] = std::max(0.0, std::floor(boxLo[a] + 0.5) - 1.5);
      boxHi[a] = std::min(r.Upper[a], std::floor(boxHi[a] + 0.5) + 1.5);
    }
  }
  // Empty-space skipping: per axis, the level-0 cell of each voxel index, its
  // offset into the cell grid and the voxel's index inside the cell (no
  // division in the loop). An empty cell's chessboard distance to the nearest
  // occupied one gives the empty cube around it that the ray leaves in one
  // step; an occupied cell's samples read its brick (the cell's gradient
  // voxels grown by one, contiguous), after its mask says the trilinear cell
  // is not all zero.
  const bool           bricks = useOctree && oct.HasBricks();
  const std::uint8_t * distance = useOctree ? oct.GetEmptyDistanceBuffer() : nullptr;
  const std::int32_t * brickOf = bricks ? oct.GetBrickOfCellBuffer() : nullptr;
  const long           be = baseBlock + 1; // brick edge
  const long           bx = 3, by = 3 * be, bz = 3 * be * be;
  std::vector<long>    cellOf[3], cellOffset[3], localOf[3];
  if (useOctree)
  {
    const auto & cg = oct.GetCellGridSize();
    const long   stride[3] = { 1, static_cast<long>(cg[0]), static_cast<long>(cg[0] * cg[1]) };
    for (unsigned d = 0; d < 3; ++d)
    {
      cellOf[d].resize(r.N[d]);
      cellOffset[d].resize(r.N[d]);
      localOf[d].resize(r.N[d]);
      for (long v = 0; v < r.N[d]; ++v)
      {
        cellOf[d][v] = v / baseBlock;
        cellOffset[d][v] = cellOf[d][v] * stride[d];
        localOf[d][v] = v - cellOf[d][v] * baseBlock;
      }
    }
  }
  const long last[3] = { r.N[0] - 1, r.N[1] - 1, r.N[2] - 1 };
  const long lastCorner[3] = { r.N[0] - 2, r.N[1] - 2, r.N[2] - 2 };
  // The trilinear value of the 3 gradient components at corner p (strides
  // ox, oy, oz in floats), weighted by lam, added to acc.
  auto trilinear = [](const float * p, long ox, long oy, long oz, const float f[3], float lam, double acc[3]) {
    const float fx = f[0], fy = f[1], fz = f[2];
    const float gx = 1.0f - fx, gy = 1.0f - fy, gz = 1.0f - fz;
    const float w00 = gy * gz, w10 = fy * gz, w01 = gy * fz, w11 = fy * fz;
    const float w000 = gx * w00, w100 = fx * w00, w010 = gx * w10, w110 = fx * w10, w001 = gx * w01, w101 = fx * w01,
                w011 = gx * w11, w111 = fx * w11;
    const float * p100 = p + ox;
    const float * p010 = p + oy;
    const float * p110 = p + ox + oy;
    const float * p001 = p + oz;
    const float * p101 = p + ox + oz;
    const float * p011 = p + oy + oz;
    const float * p111 = p + ox + oy + oz;
    for (unsigned d = 0; d < 3; ++d)
    {
      const float val = w000 * p[d] + w100 * p100[d] + w010 * p010[d] + w110 * p110[d] + w001 * p001[d] +
                        w101 * p101[d] + w011 * p011[d] + w111 * p111[d];
      acc[d] += static_cast<double>(lam * val);
    }
  };
  const unsigned             all[4] = { 0, r.NU, 0, r.NV };
  const unsigned *           box = pixels ? pixels : all;
  const unsigned             iBegin = std::min(box[0], r.NU), iEnd = std::min(box[1], r.NU);
  const unsigned             jBegin = std::min(box[2], r.NV), jEnd = std::max(jBegin, std::min(box[3], r.NV));
  std::vector<SizeValueType> samples(jEnd - jBegin, 0);
  ForEachRow(jEnd - jBegin, workUnits, [&](unsigned row) {
    const unsigned j = jBegin + row;
    SizeValueType  ns = 0;
    for (unsigned i = iBegin; i < iEnd; ++i)
    {
      double e[3], dl;
      long   k0, k1;
      double acc[3] = { 0.0, 0.0, 0.0 };
      if (PixelRayInBox(r, i, j, boxLo, boxHi, e, dl, k0, k1))
      {
        for (long k = k0; k <= k1; ++k)
        {
          const double lam = k * dl;
          double       c[3];
          long         v[3];
          for (unsigned d = 0; d < 3; ++d)
          {
            // inside the clipped box, so within [0, n - 1] up to rounding
            c[d] = std::min(std::max(r.C0[d] + lam * e[d], 0.0), r.Upper[d]);
            v[d] = std::min(static_cast<long>(c[d]), last[d]);
          }
          if (distance)
          {
            const long     cell = cellOffset[0][v[0]] + cellOffset[1][v[1]] + cellOffset[2][v[2]];
            const unsigned dist = distance[cell];
            if (dist > 0)
            {
              // Amanatides-Woo style: leave the empty cube of (2 dist - 1)^3
              // cells around this one, resume on the lambda grid.
              double texit = 1e300;
              for (unsigned d = 0; d < 3; ++d)
              {
                const long cd = cellOf[d][v[d]];
                if (e[d] > 1e-15)
                {
                  const double upper = static_cast<double>((cd + dist) * baseBlock);
                  texit = std::min(texit, (upper - r.C0[d]) / e[d]);
                }
                else if (e[d] < -1e-15)
                {
                  const double lower = static_cast<double>((cd - dist + 1) * baseBlock);
                  texit = std::min(texit, (lower - 1e-9 - r.C0[d]) / e[d]);
                }
              }
              const long kn = static_cast<long>(std::ceil(texit / dl));
              k = std::max(k, kn - 1);
              continue;
            }
            if (bricks)
            {
              // The brick of the occupied cell: floor index v (local l), corners
              // v + {0, 1}^3 inside it (zero beyond the volume), so f = c - v.
              const std::int32_t b = brickOf[cell];
              const long         l[3] = { localOf[0][v[0]], localOf[1][v[1]], localOf[2][v[2]] };
              const long         bit = (l[2] * baseBlock + l[1]) * baseBlock + l[0];
              if (!((oct.GetBrickMask(b)[bit >> 6] >> (bit & 63)) & 1u))
              {
                continue; // the eight corners are zero
              }
              ++ns;
              const float f[3] = { static_cast<float>(c[0] - static_cast<double>(v[0])),
                                   static_cast<float>(c[1] - static_cast<double>(v[1])),
                                   static_cast<float>(c[2] - static_cast<double>(v[2])) };
              trilinear(
                oct.GetBrick(b) + 3 * ((l[2] * be + l[1]) * be + l[0]), bx, by, bz, f, static_cast<float>(lam), acc);
              continue;
            }
          }
          ++ns;
          long  i0[3];
          float f[3];
          for (unsigned d = 0; d < 3; ++d)
          {
            i0[d] = std::min(v[d], lastCorner[d]);
            f[d] = static_cast<float>(c[d] - static_cast<double>(i0[d]));
          }
          trilinear(g + i0[0] * sx + i0[1] * sy + i0[2] * sz, sx, sy, sz, f, static_cast<float>(lam), acc);
        }
      }
      const size_t o = static_cast<size_t>(j) * r.NU + i;
      du[o] = static_cast<float>(r.Step * (acc[0] * r.AU[0] + acc[1] * r.AU[1] + acc[2] * r.AU[2]));
      dv[o] = static_cast<float>(r.Step * (acc[0] * r.AV[0] + acc[1] * r.AV[1] + acc[2] * r.AV[2]));
    }
    samples[row] = ns;
  });
  SizeValueType total = 0;
  for (auto s : samples)
  {
    total += s;
  }
  return total;
}

void
RenderAttenuationDRR(const Image<float, 3> *     mu,
                     const XRayViewGeometry &    view,
                     const LinearTransformType * worldToCT,
                     double                      stepMM,
                     float *                     drr,
                     unsigned int                workUnits)
{
  if (!mu)
  {
    itkGenericExceptionMacro(<< "VRT needs the attenuation image (GradientVolumeFilter::KeepAttenuationImage)");
  }
  const RaySetup r = MakeRaySetup(mu, view, worldToCT, stepMM);
  const float *  m = mu->GetBufferPointer();
  const long     sx = 1, sy = r.N[0], sz = r.N[0] * r.N[1];
  ForEachRow(r.NV, workUnits, [&](unsigned j) {
    for (unsigned i = 0; i < r.NU; ++i)
    {
      double e[3], dl;
      long   k0, k1;
      double acc = 0.0;
      if (PixelRay(r, i, j, e, dl, k0, k1))
      {
        for (long k = k0; k <= k1; ++k)
        {
          const double lam = k * dl;
          const double c[3] = { r.C0[0] + lam * e[0], r.C0[1] + lam * e[1], r.C0[2] + lam * e[2] };
          long         i0[3];
          double       f[3];
          Floor3(r, c, i0, f);
          const float * p = m + i0[0] * sx + i0[1] * sy + i0[2] * sz;
          const double  fx = f[0], fy = f[1], fz = f[2];
          acc += (1 - fz) * ((1 - fy) * ((1 - fx) * p[0] + fx * p[sx]) + fy * ((1 - fx) * p[sy] + fx * p[sx + sy])) +
                 fz * ((1 - fy) * ((1 - fx) * p[sz] + fx * p[sx + sz]) +
                       fy * ((1 - fx) * p[sy + sz] + fx * p[sx + sy + sz]));
        }
      }
      drr[static_cast<size_t>(j) * r.NU + i] = static_cast<float>(acc * r.Step);
    }
  });
}

void
SobelGradient2D(const float * image, unsigned int nx, unsigned int ny, float * gx, float * gy)
{
  auto at = [&](long i, long j) {
    i = std::min<long>(std::max<long>(i, 0), nx - 1);
    j = std::min<long>(std::max<long>(j, 0), ny - 1);
    return static_cast<double>(image[static_cast<size_t>(j) * nx + i]);
  };
  for (long j = 0; j < static_cast<long>(ny); ++j)
  {
    for (long i = 0; i < static_cast<long>(nx); ++i)
    {
      const double x = (at(i + 1, j - 1) + 2 * at(i + 1, j) + at(i + 1, j + 1)) -
                       (at(i - 1, j - 1) + 2 * at(i - 1, j) + at(i - 1, j + 1));
      const double y = (at(i - 1, j + 1) + 2 * at(i, j + 1) + at(i + 1, j + 1)) -
                       (at(i - 1, j - 1) + 2 * at(i, j - 1) + at(i + 1, j - 1));
      gx[static_cast<size_t>(j) * nx + i] = static_cast<float>(x / 8.0);
      gy[static_cast<size_t>(j) * nx + i] = static_cast<float>(y / 8.0);
    }
  }
}

void
GaussianSmooth2D(float * image, unsigned int nx, unsigned int ny, double sigma)
{
  if (!(sigma > 0.0))
  {
    return;
  }
  const int           rad = std::max(1, static_cast<int>(std::ceil(3.0 * sigma)));
  std::vector<double> k(2 * rad + 1);
  double              s = 0.0;
  for (int t = -rad; t <= rad; ++t)
  {
    k[t + rad] = std::exp(-0.5 * t * t / (sigma * sigma));
    s += k[t + rad];
  }
  for (auto & v : k)
  {
    v /= s;
  }
  // Same sums as the direct form (taps in the order t = -rad..rad, double
  // accumulation), so the result is bit-identical; only the edge clamping is
  // confined to the border pixels and both passes run along rows (vectorised
  // across pixels).
  const long          n = static_cast<long>(nx), m = static_cast<long>(ny);
  std::vector<float>  tmp(static_cast<size_t>(nx) * ny);
  std::vector<double> acc(nx);
  for (long j = 0; j < m; ++j)
  {
    const float * row = image + j * n;
    float *       out = tmp.data() + j * n;
    auto          clamped = [&](long i) {
      double a = 0.0;
      for (int t = -rad; t <= rad; ++t)
      {
        a += k[t + rad] * row[std::min<long>(std::max<long>(i + t, 0), n - 1)];
      }
      out[i] = static_cast<float>(a);
    };
    const long lo = std::min<long>(rad, n), hi = std::max<long>(lo, n - rad);
    for (long i = 0; i < lo; ++i)
    {
      clamped(i);
    }
    std::fill(acc.begin() + lo, acc.begin() + hi, 0.0);
    for (int t = 0; t <= 2 * rad; ++t)
    {
      const double  w = k[t];
      const float * p = row + t - rad;
      for (long i = lo; i < hi; ++i)
      {
        acc[i] += w * p[i];
      }
    }
    for (long i = lo; i < hi; ++i)
    {
      out[i] = static_cast<float>(acc[i]);
    }
    for (long i = hi; i < n; ++i)
    {
      clamped(i);
    }
  }
  for (long j = 0; j < m; ++j)
  {
    std::fill(acc.begin(), acc.end(), 0.0);
    for (int t = -rad; t <= rad; ++t)
    {
      const double  w = k[t + rad];
      const float * src = tmp.data() + std::min<long>(std::max<long>(j + t, 0), m - 1) * n;
      for (long i = 0; i < n; ++i)
      {
        acc[i] += w * src[i];
      }
    }
    float * out = image + j * n;
    for (long i = 0; i < n; ++i)
    {
      out[i] = static_cast<float>(acc[i]);
    }
  }
}

XRayViewGeometry
ShrinkView(const XRayViewGeometry & view, unsigned int factor)
{
  if (factor <= 1)
  {
    return view;
  }
  XRayViewGeometry::SizeType size;
  for (unsigned d = 0; d < 2; ++d)
  {
    size[d] = view.GetSize()[d] / factor;
    if (size[d] < 1)
    {
      itkGenericExceptionMacro(<< "shrink factor " << factor << " is larger than the detector " << view.GetSize());
    }
  }
  XRayViewGeometry::SpacingType sp;
  sp[0] = view.GetSpacing()[0] * factor;
  sp[1] = view.GetSpacing()[1] * factor;
  const double     off = 0.5 * (factor - 1.0);
  auto             origin = view.GetDetectorPoint(off, off);
  XRayViewGeometry out(
    view.GetSource(), origin, view.GetDetectorU(), view.GetDetectorV(), sp, size, view.GetIntensity());
  return out;
}

Image<float, 2>::Pointer
ShrinkImage(const Image<float, 2> * image, unsigned int factor)
{
  auto       out = Image<float, 2>::New();
  const auto sz = image->GetBufferedRegion().GetSize();
  Size<2>    osz;
  osz[0] = sz[0] / std::max(1u, factor);
  osz[1] = sz[1] / std::max(1u, factor);
  out->SetRegions(osz);
  auto sp = image->GetSpacing();
  sp[0] *= factor;
  sp[1] *= factor;
  out->SetSpacing(sp);
  out->Allocate();
  const float * in = image->GetBufferPointer();
  float *       o = out->GetBufferPointer();
  for (SizeValueType j = 0; j < osz[1]; ++j)
  {
    for (SizeValueType i = 0; i < osz[0]; ++i)
    {
      double a = 0.0;
      for (unsigned b = 0; b < factor; ++b)
      {
        for (unsigned c = 0; c < factor; ++c)
        {
          a += in[(j * factor + b) * sz[0] + i * factor + c];
        }
      }
      o[j * osz[0] + i] = static_cast<float>(a / (factor * factor));
    }
  }
  return out;
}
} // namespace detail
} // namespace spinereg

// ---------------------------------------------------------------- filter

VolumeGradientRenderingFilter::VolumeGradientRenderingFilter()
{
  this->AddRequiredInputName("GradientVolume");
  this->SetNumberOfRequiredOutputs(2);
  this->SetNthOutput(0, this->MakeOutput(0));
  this->SetNthOutput(1, this->MakeOutput(1));
}

void
VolumeGradientRenderingFilter::GenerateOutputInformation()
{
  if (!m_View.IsValid())
  {
    itkExceptionMacro(<< "no valid view set");
  }
  for (unsigned k = 0; k < 2; ++k)
  {
    auto *                      out = this->GetOutput(k);
    OutputImageType::RegionType region;
    region.SetSize(m_View.GetSize());
    out->SetLargestPossibleRegion(region);
    OutputImageType::SpacingType sp;
    sp[0] = m_View.GetSpacing()[0];
    sp[1] = m_View.GetSpacing()[1];
    out->SetSpacing(sp);
    OutputImageType::PointType o;
    o.Fill(0.0);
    out->SetOrigin(o);
    OutputImageType::DirectionType d;
    d.SetIdentity();
    out->SetDirection(d);
  }
}

void
VolumeGradientRenderingFilter::EnlargeOutputRequestedRegion(DataObject * output)
{
  // Both images whole: the renderer writes whole-image buffers.
  Superclass::EnlargeOutputRequestedRegion(output);
  this->GetOutput(0)->SetRequestedRegionToLargestPossibleRegion();
  this->GetOutput(1)->SetRequestedRegionToLargestPossibleRegion();
}

void
VolumeGradientRenderingFilter::BeforeThreadedGenerateData()
{
  m_NumberOfSamples = 0;
}

void
VolumeGradientRenderingFilter::DynamicThreadedGenerateData(const OutputImageRegionType & outputRegionForThread)
{
  // Each pixel's ray is independent: the region's pixels, written into the
  // whole-image buffers (row-major, as the outputs).
  const auto                  start = outputRegionForThread.GetIndex();
  const auto                  size = outputRegionForThread.GetSize();
  const unsigned int          pixels[4] = { static_cast<unsigned>(start[0]),
                                            static_cast<unsigned>(start[0] + size[0]),
                                            static_cast<unsigned>(start[1]),
                                            static_cast<unsigned>(start[1] + size[1]) };
  const SizeValueType         samples = spinereg::detail::RenderGradientImages(*this->GetGradientVolume(),
                                                                       m_View,
                                                                       m_Transform.GetPointer(),
                                                                       m_StepLength,
                                                                       m_UseOctree,
                                                                       this->GetOutput(0)->GetBufferPointer(),
                                                                       this->GetOutput(1)->GetBufferPointer(),
                                                                       1,
                                                                       pixels);
  std::lock_guard<std::mutex> lock(m_SamplesMutex);
  m_NumberOfSamples += samples;
}

void
VolumeGradientRenderingFilter::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "StepLength: " << m_StepLength << std::endl;
  os << indent << "UseOctree: " << m_UseOctree << std::endl;
  os << indent << "View: " << m_View << std::endl;
  os << indent << "NumberOfSamples: " << m_NumberOfSamples << std::endl;
}

} // namespace itk
