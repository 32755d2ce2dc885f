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
                     unsigned int                workUnits)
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
  double boxLo[3], boxHi[3];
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
  std::vector<SizeValueType> samples(r.NV, 0);
  ForEachRow(r.NV, workUnits, [&](unsigned j) {
    SizeValueType ns = 0;
    for (unsigned i = 0; i < r.NU; ++i)
    {
      double e[3], dl;
      long   k0, k1;
      double acc[3] = { 0.0, 0.0, 0.0 };
      // The occupied level-0 cell the last sample was in (no query while inside it).
      long occLo[3] = { -1, -1, -1 };
      if (PixelRayInBox(r, i, j, boxLo, boxHi, e, dl, k0, k1))
      {
        for (long k = k0; k <= k1; ++k)
        {
          const double lam = k * dl;
          const double c[3] = { r.C0[0] + lam * e[0], r.C0[1] + lam * e[1], r.C0[2] + lam * e[2] };
          long         i0[3];
          double       f[3];
          Floor3(r, c, i0, f);
          if (useOctree)
          {
            std::array<long, 3> idx{ { std::min<long>(static_cast<long>(std::max(c[0], 0.0)), r.N[0] - 1),
                                       std::min<long>(static_cast<long>(std::max(c[1], 0.0)), r.N[1] - 1),
                                       std::min<long>(static_cast<long>(std::max(c[2], 0.0)), r.N[2] - 1) } };
            const bool          sameCell = idx[0] >= occLo[0] && idx[0] < occLo[0] + baseBlock && idx[1] >= occLo[1] &&
                                  idx[1] < occLo[1] + baseBlock && idx[2] >= occLo[2] && idx[2] < occLo[2] + baseBlock;
            std::array<long, 3> lower;
            const unsigned      cs = sameCell ? 0u : oct.EmptyCellAt(idx, lower);
            if (!sameCell && cs == 0)
            {
              for (unsigned d = 0; d < 3; ++d)
              {
                occLo[d] = (idx[d] / baseBlock) * baseBlock;
              }
            }
            if (cs > 0)
            {
              // Amanatides-Woo style: leave the empty cube, resume on the lambda grid.
              double texit = 1e300;
              for (unsigned d = 0; d < 3; ++d)
              {
                if (e[d] > 1e-15)
                {
                  texit = std::min(texit, (lower[d] + static_cast<double>(cs) - r.C0[d]) / e[d]);
                }
                else if (e[d] < -1e-15)
                {
                  texit = std::min(texit, (lower[d] - 1e-9 - r.C0[d]) / e[d]);
                }
              }
              const long kn = static_cast<long>(std::ceil(texit / dl));
              k = std::max(k, kn - 1);
              continue;
            }
          }
          ++ns;
          const float * p = g + i0[0] * sx + i0[1] * sy + i0[2] * sz;
          const double  fx = f[0], fy = f[1], fz = f[2];
          const double  w000 = (1 - fx) * (1 - fy) * (1 - fz), w100 = fx * (1 - fy) * (1 - fz),
                       w010 = (1 - fx) * fy * (1 - fz), w110 = fx * fy * (1 - fz), w001 = (1 - fx) * (1 - fy) * fz,
                       w101 = fx * (1 - fy) * fz, w011 = (1 - fx) * fy * fz, w111 = fx * fy * fz;
          for (unsigned d = 0; d < 3; ++d)
          {
            const double v = w000 * p[d] + w100 * p[sx + d] + w010 * p[sy + d] + w110 * p[sx + sy + d] +
                             w001 * p[sz + d] + w101 * p[sx + sz + d] + w011 * p[sy + sz + d] +
                             w111 * p[sx + sy + sz + d];
            acc[d] += lam * v;
          }
        }
      }
      const size_t o = static_cast<size_t>(j) * r.NU + i;
      du[o] = static_cast<float>(r.Step * (acc[0] * r.AU[0] + acc[1] * r.AU[1] + acc[2] * r.AU[2]));
      dv[o] = static_cast<float>(r.Step * (acc[0] * r.AV[0] + acc[1] * r.AV[1] + acc[2] * r.AV[2]));
    }
    samples[j] = ns;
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
  std::vector<float> tmp(static_cast<size_t>(nx) * ny);
  for (long j = 0; j < static_cast<long>(ny); ++j)
  {
    for (long i = 0; i < static_cast<long>(nx); ++i)
    {
      double a = 0.0;
      for (int t = -rad; t <= rad; ++t)
      {
        const long ii = std::min<long>(std::max<long>(i + t, 0), nx - 1);
        a += k[t + rad] * image[j * nx + ii];
      }
      tmp[j * nx + i] = static_cast<float>(a);
    }
  }
  for (long j = 0; j < static_cast<long>(ny); ++j)
  {
    for (long i = 0; i < static_cast<long>(nx); ++i)
    {
      double a = 0.0;
      for (int t = -rad; t <= rad; ++t)
      {
        const long jj = std::min<long>(std::max<long>(j + t, 0), ny - 1);
        a += k[t + rad] * tmp[jj * nx + i];
      }
      image[j * nx + i] = static_cast<float>(a);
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
VolumeGradientRenderingFilter::GenerateData()
{
  if (!m_GradientVolume)
  {
    itkExceptionMacro(<< "no GradientVolume set");
  }
  auto * ou = this->GetOutput(0);
  auto * ov = this->GetOutput(1);
  for (auto * o : { ou, ov })
  {
    o->SetBufferedRegion(o->GetLargestPossibleRegion());
    o->Allocate();
  }
  m_NumberOfSamples = spinereg::detail::RenderGradientImages(*m_GradientVolume,
                                                             m_View,
                                                             m_Transform.GetPointer(),
                                                             m_StepLength,
                                                             m_UseOctree,
                                                             ou->GetBufferPointer(),
                                                             ov->GetBufferPointer(),
                                                             this->GetNumberOfWorkUnits());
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
