/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkVolumeGradientImageToImageMetric.h"
#include "itkMultiThreaderBase.h"
#include "itkSpineRegIO.h"

#include <algorithm>
#include <cmath>

namespace itk
{
using namespace spinereg;

VolumeGradientImageToImageMetric::ModeEnum
VolumeGradientImageToImageMetric::ModeFromString(const std::string & name)
{
  if (name == "vrt")
  {
    return ModeEnum::VRT;
  }
  if (name == "vgr")
  {
    return ModeEnum::VGR;
  }
  if (name == "vgc")
  {
    return ModeEnum::VGC;
  }
  if (name == "nvgc" || name == "normalized-vgc")
  {
    return ModeEnum::NormalizedVGC;
  }
  itkGenericExceptionMacro(<< "unknown volume-gradient method \"" << name << "\" (vrt, vgr, vgc or nvgc)");
}

std::string
VolumeGradientImageToImageMetric::ModeToString(ModeEnum mode)
{
  switch (mode)
  {
    case ModeEnum::VRT:
      return "vrt";
    case ModeEnum::VGR:
      return "vgr";
    case ModeEnum::VGC:
      return "vgc";
    case ModeEnum::NormalizedVGC:
      return "nvgc";
  }
  return "?";
}

void
VolumeGradientImageToImageMetric::AddView(const XRayViewGeometry & view, const XRayImageType * xray)
{
  if (!xray)
  {
    itkExceptionMacro(<< "AddView: null X-ray image for view " << m_Views.size());
  }
  view.Validate();
  ViewData vd;
  vd.View = view;
  vd.XRay = xray;
  m_Views.push_back(std::move(vd));
  m_Initialized = false;
  this->Modified();
}

void
VolumeGradientImageToImageMetric::ClearViews()
{
  m_Views.clear();
  m_Initialized = false;
  this->Modified();
}

double
VolumeGradientImageToImageMetric::ResolvedStep() const
{
  if (m_StepLength > 0.0)
  {
    return m_StepLength;
  }
  const auto & sp = m_GradientVolume->GradientImage ? m_GradientVolume->GradientImage->GetSpacing()
                                                    : m_GradientVolume->AttenuationImage->GetSpacing();
  return std::min(sp[0], std::min(sp[1], sp[2]));
}

namespace
{
void
GradientsOf(const Image<float, 2> *  img,
            const XRayViewGeometry & view,
            double                   sigma,
            std::vector<float> &     gx,
            std::vector<float> &     gy,
            unsigned                 viewIndex)
{
  const unsigned     nx = view.GetSize()[0], ny = view.GetSize()[1];
  const size_t       n = static_cast<size_t>(nx) * ny;
  std::vector<float> x(img->GetBufferPointer(), img->GetBufferPointer() + n);
  if (view.GetIntensity() == XRayViewGeometry::IntensityType::Raw)
  {
    const float mx = *std::max_element(x.begin(), x.end());
    if (!(mx > 0.0f))
    {
      itkGenericExceptionMacro(<< "X-ray of view " << viewIndex << " is raw intensity but has no positive pixel");
    }
    for (auto & v : x)
    {
      v = static_cast<float>(-std::log(std::max(static_cast<double>(v), 1e-6 * mx) / mx));
    }
  }
  spinereg::detail::GaussianSmooth2D(x.data(), nx, ny, sigma);
  gx.resize(n);
  gy.resize(n);
  spinereg::detail::SobelGradient2D(x.data(), nx, ny, gx.data(), gy.data());
  // Zero the outer ring so a voxel's splat fades to 0 as it leaves the
  // detector (the VGC value stays continuous in the pose).
  for (unsigned i = 0; i < nx; ++i)
  {
    gx[i] = gy[i] = gx[(ny - 1) * static_cast<size_t>(nx) + i] = gy[(ny - 1) * static_cast<size_t>(nx) + i] = 0.0f;
  }
  for (unsigned j = 0; j < ny; ++j)
  {
    gx[j * static_cast<size_t>(nx)] = gy[j * static_cast<size_t>(nx)] = 0.0f;
    gx[j * static_cast<size_t>(nx) + nx - 1] = gy[j * static_cast<size_t>(nx) + nx - 1] = 0.0f;
  }
  double s = 0, ss = 0;
  for (size_t k = 0; k < n; ++k)
  {
    s += gx[k] + gy[k];
    ss += static_cast<double>(gx[k]) * gx[k] + static_cast<double>(gy[k]) * gy[k];
  }
  const double var = ss / (2.0 * n) - (s / (2.0 * n)) * (s / (2.0 * n));
  if (!(var > 1e-20))
  {
    itkGenericExceptionMacro(<< "X-ray of view " << viewIndex
                             << " is blank: its gradient images have zero variance, nothing to register to");
  }
}

/** Per-evaluation projection of CT points onto a view: h = K x + k0. */
struct SplatSetup
{
  double K[3][3];
  double k0[3];
  double AU[3], AV[3]; // detector pixel axes in CT space
  // derivative terms, per parameter
  std::vector<std::array<double, 9>> H;
  std::vector<std::array<double, 3>> r, dAU, dAV;
};

SplatSetup
MakeSplatSetup(const XRayViewGeometry & view, const LinearTransformType * T, bool withDerivative)
{
  SplatSetup   s;
  const auto   P = view.GetProjectionMatrix();
  const auto & M = T->GetMatrix();
  const auto   Minv = M.GetInverse();
  const auto & b = T->GetOffset();
  double       Ainv[3][3], A[3][3];
  for (unsigned i = 0; i < 3; ++i)
  {
    for (unsigned j = 0; j < 3; ++j)
    {
      Ainv[i][j] = Minv(i, j);
      A[i][j] = M(i, j);
    }
  }
  for (unsigned i = 0; i < 3; ++i)
  {
    for (unsigned j = 0; j < 3; ++j)
    {
      s.K[i][j] = P(i, 0) * Ainv[0][j] + P(i, 1) * Ainv[1][j] + P(i, 2) * Ainv[2][j];
    }
  }
  for (unsigned i = 0; i < 3; ++i)
  {
    s.k0[i] = P(i, 3) - (s.K[i][0] * b[0] + s.K[i][1] * b[1] + s.K[i][2] * b[2]);
  }
  double U[3], V[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    U[d] = view.GetDetectorU()[d] * view.GetSpacing()[0];
    V[d] = view.GetDetectorV()[d] * view.GetSpacing()[1];
  }
  for (unsigned i = 0; i < 3; ++i)
  {
    s.AU[i] = A[i][0] * U[0] + A[i][1] * U[1] + A[i][2] * U[2];
    s.AV[i] = A[i][0] * V[0] + A[i][1] * V[1] + A[i][2] * V[2];
  }
  if (!withDerivative)
  {
    return s;
  }
  const unsigned                      np = T->GetNumberOfParameters();
  LinearTransformType::JacobianType   J0, Jj;
  LinearTransformType::InputPointType p;
  p.Fill(0.0);
  T->ComputeJacobianWithRespectToParameters(p, J0);
  std::vector<std::array<double, 9>> D(np);
  for (unsigned j = 0; j < 3; ++j)
  {
    p.Fill(0.0);
    p[j] = 1.0;
    T->ComputeJacobianWithRespectToParameters(p, Jj);
    for (unsigned k = 0; k < np; ++k)
    {
      for (unsigned i = 0; i < 3; ++i)
      {
        D[k][i * 3 + j] = Jj(i, k) - J0(i, k);
      }
    }
  }
  s.H.resize(np);
  s.r.resize(np);
  s.dAU.resize(np);
  s.dAV.resize(np);
  for (unsigned k = 0; k < np; ++k)
  {
    // H_k = -K D_k Ainv ; r_k = -H_k b - K e_k
    double KD[3][3];
    for (unsigned i = 0; i < 3; ++i)
    {
      for (unsigned j = 0; j < 3; ++j)
      {
        KD[i][j] = s.K[i][0] * D[k][0 * 3 + j] + s.K[i][1] * D[k][1 * 3 + j] + s.K[i][2] * D[k][2 * 3 + j];
      }
    }
    for (unsigned i = 0; i < 3; ++i)
    {
      for (unsigned j = 0; j < 3; ++j)
      {
        s.H[k][i * 3 + j] = -(KD[i][0] * Ainv[0][j] + KD[i][1] * Ainv[1][j] + KD[i][2] * Ainv[2][j]);
      }
    }
    for (unsigned i = 0; i < 3; ++i)
    {
      const double Hb = s.H[k][i * 3 + 0] * b[0] + s.H[k][i * 3 + 1] * b[1] + s.H[k][i * 3 + 2] * b[2];
      const double Ke = s.K[i][0] * J0(0, k) + s.K[i][1] * J0(1, k) + s.K[i][2] * J0(2, k);
      s.r[k][i] = -Hb - Ke;
      s.dAU[k][i] = D[k][i * 3 + 0] * U[0] + D[k][i * 3 + 1] * U[1] + D[k][i * 3 + 2] * U[2];
      s.dAV[k][i] = D[k][i * 3 + 0] * V[0] + D[k][i * 3 + 1] * V[1] + D[k][i * 3 + 2] * V[2];
    }
  }
  return s;
}

template <typename TFunc>
void
ParallelChunks(SizeValueType nChunks, unsigned int workUnits, const TFunc & f)
{
  if (workUnits <= 1 || nChunks <= 1)
  {
    for (SizeValueType c = 0; c < nChunks; ++c)
    {
      f(c);
    }
    return;
  }
  auto mt = MultiThreaderBase::New();
  mt->SetNumberOfWorkUnits(workUnits);
  mt->ParallelizeArray(0, nChunks, f, nullptr);
}
} // namespace

void
VolumeGradientImageToImageMetric::Initialize()
{
  if (!m_GradientVolume)
  {
    itkExceptionMacro(<< "no GradientVolume set");
  }
  // A GradientVolumeFilter's output: bring it up to date (as ITK's metrics do their images).
  if (m_GradientVolume->GetSource())
  {
    m_GradientVolume->GetSource()->Update();
  }
  if (!m_Transform)
  {
    itkExceptionMacro(<< "no transform set");
  }
  if (m_Views.empty())
  {
    itkExceptionMacro(<< "no X-ray view added");
  }
  if (m_GradientVolume->Voxels.empty())
  {
    itkExceptionMacro(<< "the gradient volume has no significant voxel");
  }
  if (m_DetectorShrinkFactor < 1)
  {
    itkExceptionMacro(<< "DetectorShrinkFactor must be >= 1");
  }
  switch (m_Mode)
  {
    case ModeEnum::VRT:
      if (!m_GradientVolume->AttenuationImage)
      {
        itkExceptionMacro(<< "VRT needs the attenuation image (GradientVolumeFilter::KeepAttenuationImageOn)");
      }
      break;
    case ModeEnum::VGR:
      if (!m_GradientVolume->GradientImage || (m_UseOctree && !m_GradientVolume->Octree.IsBuilt()))
      {
        itkExceptionMacro(<< "VGR needs the dense gradient image and (with UseOctree) the octree");
      }
      break;
    default:
      break;
  }
  double sumG = 0.0;
  for (const auto & v : m_GradientVolume->Voxels)
  {
    sumG += std::sqrt(static_cast<double>(v.Gradient[0]) * v.Gradient[0] +
                      static_cast<double>(v.Gradient[1]) * v.Gradient[1] +
                      static_cast<double>(v.Gradient[2]) * v.Gradient[2]);
  }
  for (unsigned k = 0; k < m_Views.size(); ++k)
  {
    ViewData & vd = m_Views[k];
    vd.View.CheckImageMatches(vd.XRay, "X-ray of view " + std::to_string(k));
    CheckImageIsUsable(vd.XRay.GetPointer(), "X-ray of view " + std::to_string(k));
    GradientsOf(vd.XRay, vd.View, m_XRaySmoothingSigma, vd.Xu, vd.Xv, k);
    vd.Xuv.resize(2 * vd.Xu.size());
    for (size_t i = 0; i < vd.Xu.size(); ++i)
    {
      vd.Xuv[2 * i] = vd.Xu[i];
      vd.Xuv[2 * i + 1] = vd.Xv[i];
    }
    double ss = 0.0;
    for (size_t i = 0; i < vd.Xu.size(); ++i)
    {
      ss += static_cast<double>(vd.Xu[i]) * vd.Xu[i] + static_cast<double>(vd.Xv[i]) * vd.Xv[i];
    }
    const double rms = std::sqrt(ss / (2.0 * vd.Xu.size()));
    vd.VGCNormalisation = sumG * 0.5 * (vd.View.GetSpacing()[0] + vd.View.GetSpacing()[1]) * rms;
    vd.Compared = spinereg::detail::ShrinkView(vd.View, m_DetectorShrinkFactor);
    if (m_DetectorShrinkFactor > 1)
    {
      auto small = spinereg::detail::ShrinkImage(vd.XRay, m_DetectorShrinkFactor);
      GradientsOf(small, vd.Compared, m_XRaySmoothingSigma, vd.Cu, vd.Cv, k);
    }
    else
    {
      vd.Cu = vd.Xu;
      vd.Cv = vd.Xv;
    }
  }
  m_Initialized = true;
  SizeValueType projected = 0;
  for (unsigned k = 0; k < m_Views.size(); ++k)
  {
    projected += this->CountProjectedVoxels(k);
  }
  if (projected == 0)
  {
    m_Initialized = false;
    itkExceptionMacro(<< "no overlap: none of the " << m_GradientVolume->Voxels.size()
                      << " significant CT voxels projects onto any detector at the initial pose");
  }
}

VolumeGradientImageToImageMetric::TransformType::Pointer
VolumeGradientImageToImageMetric::MakeTransformAt(const ParametersType & parameters) const
{
  LightObject::Pointer another = m_Transform->CreateAnother();
  auto *               t = dynamic_cast<TransformType *>(another.GetPointer());
  if (!t)
  {
    itkExceptionMacro(<< "cannot copy the transform");
  }
  TransformType::Pointer T = t;
  T->SetFixedParameters(m_Transform->GetFixedParameters());
  if (parameters.GetSize() != m_Transform->GetNumberOfParameters())
  {
    itkExceptionMacro(<< "parameter vector has " << parameters.GetSize() << " entries, the transform "
                      << m_Transform->GetNumberOfParameters());
  }
  T->SetParameters(parameters);
  return T;
}

SizeValueType
VolumeGradientImageToImageMetric::CountProjectedVoxels(unsigned int view) const
{
  const ViewData & vd = m_Views.at(view);
  const auto       s = MakeSplatSetup(vd.View, m_Transform, false);
  const double     umax = vd.View.GetSize()[0] - 1.0, vmax = vd.View.GetSize()[1] - 1.0;
  SizeValueType    n = 0;
  for (const auto & v : m_GradientVolume->Voxels)
  {
    const double x[3] = { v.Position[0], v.Position[1], v.Position[2] };
    double       h[3];
    for (unsigned i = 0; i < 3; ++i)
    {
      h[i] = s.K[i][0] * x[0] + s.K[i][1] * x[1] + s.K[i][2] * x[2] + s.k0[i];
    }
    if (!(h[2] > 1e-12))
    {
      continue;
    }
    const double pi = h[0] / h[2], pj = h[1] / h[2];
    n += (pi >= 0.0 && pi <= umax && pj >= 0.0 && pj <= vmax) ? 1 : 0;
  }
  return n;
}

double
VolumeGradientImageToImageMetric::SplatVGC(const ViewData &      vd,
                                           const TransformType * T,
                                           double *              gradient,
                                           unsigned int          workUnits) const
{
  const bool              withD = gradient != nullptr;
  const auto              s = MakeSplatSetup(vd.View, T, withD);
  const unsigned          np = T->GetNumberOfParameters();
  const long              nu = vd.View.GetSize()[0], nv = vd.View.GetSize()[1];
  const double            umax = nu - 1.0, vmax = nv - 1.0;
  const auto &            vox = m_GradientVolume->Voxels;
  const SizeValueType     nvox = vox.size();
  constexpr SizeValueType chunk = 4096;
  const SizeValueType     nChunks = (nvox + chunk - 1) / chunk;
  const unsigned          stride = 1 + (withD ? np : 0);
  std::vector<double>     partial(nChunks * stride, 0.0);
  const float *           Xuv = vd.Xuv.data();
  ParallelChunks(nChunks, workUnits, [&](SizeValueType c) {
    double *            acc = partial.data() + c * stride;
    const SizeValueType end = std::min(nvox, (c + 1) * chunk);
    for (SizeValueType q = c * chunk; q < end; ++q)
    {
      const auto & v = vox[q];
      const double x[3] = { v.Position[0], v.Position[1], v.Position[2] };
      double       h[3];
      for (unsigned i = 0; i < 3; ++i)
      {
        h[i] = s.K[i][0] * x[0] + s.K[i][1] * x[1] + s.K[i][2] * x[2] + s.k0[i];
      }
      if (!(h[2] > 1e-12))
      {
        continue;
      }
      const double pi = h[0] / h[2], pj = h[1] / h[2];
      if (!(pi >= 0.0 && pi <= umax && pj >= 0.0 && pj <= vmax))
      {
        continue;
      }
      long i0 = std::min<long>(static_cast<long>(pi), nu - 2);
      long j0 = std::min<long>(static_cast<long>(pj), nv - 2);
      i0 = std::max<long>(i0, 0);
      j0 = std::max<long>(j0, 0);
      const double  fx = pi - i0, fy = pj - j0;
      const float * r0 = Xuv + 2 * (j0 * nu + i0); // (u, v) of pixels (i0, j0) and (i0 + 1, j0)
      const float * r1 = r0 + 2 * nu;              // the row below
      const double  u00 = r0[0], u10 = r0[2], u01 = r1[0], u11 = r1[2];
      const double  v00 = r0[1], v10 = r0[3], v01 = r1[1], v11 = r1[3];
      const double  xu = (1 - fy) * ((1 - fx) * u00 + fx * u10) + fy * ((1 - fx) * u01 + fx * u11);
      const double  xv = (1 - fy) * ((1 - fx) * v00 + fx * v10) + fy * ((1 - fx) * v01 + fx * v11);
      const double  g[3] = { v.Gradient[0], v.Gradient[1], v.Gradient[2] };
      const double  gu = g[0] * s.AU[0] + g[1] * s.AU[1] + g[2] * s.AU[2];
      const double  gv = g[0] * s.AV[0] + g[1] * s.AV[1] + g[2] * s.AV[2];
      const double  inner = gu * xu + gv * xv;
      acc[0] += h[2] * inner;
      if (withD)
      {
        const double xu_i = (1 - fy) * (u10 - u00) + fy * (u11 - u01);
        const double xu_j = (1 - fx) * (u01 - u00) + fx * (u11 - u10);
        const double xv_i = (1 - fy) * (v10 - v00) + fy * (v11 - v01);
        const double xv_j = (1 - fx) * (v01 - v00) + fx * (v11 - v10);
        for (unsigned k = 0; k < np; ++k)
        {
          const auto & H = s.H[k];
          double       dh[3];
          for (unsigned i = 0; i < 3; ++i)
          {
            dh[i] = H[i * 3] * x[0] + H[i * 3 + 1] * x[1] + H[i * 3 + 2] * x[2] + s.r[k][i];
          }
          const double dpi = (dh[0] - pi * dh[2]) / h[2];
          const double dpj = (dh[1] - pj * dh[2]) / h[2];
          const double dgu = g[0] * s.dAU[k][0] + g[1] * s.dAU[k][1] + g[2] * s.dAU[k][2];
          const double dgv = g[0] * s.dAV[k][0] + g[1] * s.dAV[k][1] + g[2] * s.dAV[k][2];
          acc[1 + k] += dh[2] * inner +
                        h[2] * (dgu * xu + dgv * xv + gu * (xu_i * dpi + xu_j * dpj) + gv * (xv_i * dpi + xv_j * dpj));
        }
      }
    }
  });
  double value = 0.0;
  for (SizeValueType c = 0; c < nChunks; ++c)
  {
    value += partial[c * stride];
    if (withD)
    {
      for (unsigned k = 0; k < np; ++k)
      {
        gradient[k] += partial[c * stride + 1 + k] / vd.VGCNormalisation;
      }
    }
  }
  return value / vd.VGCNormalisation;
}

void
VolumeGradientImageToImageMetric::SplatBuffers(const ViewData &      vd,
                                               const TransformType * T,
                                               float *               iu,
                                               float *               iv) const
{
  const auto   s = MakeSplatSetup(vd.Compared, T, false);
  const long   nu = vd.Compared.GetSize()[0], nv = vd.Compared.GetSize()[1];
  const double umax = nu - 1.0, vmax = nv - 1.0;
  std::fill(iu, iu + nu * nv, 0.0f);
  std::fill(iv, iv + nu * nv, 0.0f);
  for (const auto & v : m_GradientVolume->Voxels)
  {
    const double x[3] = { v.Position[0], v.Position[1], v.Position[2] };
    double       h[3];
    for (unsigned i = 0; i < 3; ++i)
    {
      h[i] = s.K[i][0] * x[0] + s.K[i][1] * x[1] + s.K[i][2] * x[2] + s.k0[i];
    }
    if (!(h[2] > 1e-12))
    {
      continue;
    }
    const double pi = h[0] / h[2], pj = h[1] / h[2];
    if (!(pi >= 0.0 && pi <= umax && pj >= 0.0 && pj <= vmax))
    {
      continue;
    }
    const long   i0 = std::max<long>(0, std::min<long>(static_cast<long>(pi), nu - 2));
    const long   j0 = std::max<long>(0, std::min<long>(static_cast<long>(pj), nv - 2));
    const double fx = pi - i0, fy = pj - j0;
    const double g[3] = { v.Gradient[0], v.Gradient[1], v.Gradient[2] };
    const double cu = h[2] * (g[0] * s.AU[0] + g[1] * s.AU[1] + g[2] * s.AU[2]);
    const double cv = h[2] * (g[0] * s.AV[0] + g[1] * s.AV[1] + g[2] * s.AV[2]);
    const long   o = j0 * nu + i0;
    const double w[4] = { (1 - fx) * (1 - fy), fx * (1 - fy), (1 - fx) * fy, fx * fy };
    const long   off[4] = { o, o + 1, o + nu, o + nu + 1 };
    for (unsigned t = 0; t < 4; ++t)
    {
      iu[off[t]] += static_cast<float>(w[t] * cu);
      iv[off[t]] += static_cast<float>(w[t] * cv);
    }
  }
}

double
VolumeGradientImageToImageMetric::ViewSimilarity(const ViewData &      vd,
                                                 const TransformType * T,
                                                 unsigned int          workUnits) const
{
  if (m_Mode == ModeEnum::VGC)
  {
    return this->SplatVGC(vd, T, nullptr, workUnits);
  }
  const unsigned     nu = vd.Compared.GetSize()[0], nv = vd.Compared.GetSize()[1];
  const size_t       n = static_cast<size_t>(nu) * nv;
  std::vector<float> iu(n), iv(n);
  switch (m_Mode)
  {
    case ModeEnum::VRT:
    {
      std::vector<float> drr(n);
      spinereg::detail::RenderAttenuationDRR(
        m_GradientVolume->AttenuationImage, vd.Compared, T, this->ResolvedStep(), drr.data(), workUnits);
      spinereg::detail::GaussianSmooth2D(drr.data(), nu, nv, m_XRaySmoothingSigma);
      spinereg::detail::SobelGradient2D(drr.data(), nu, nv, iu.data(), iv.data());
      break;
    }
    case ModeEnum::VGR:
      spinereg::detail::RenderGradientImages(
        *m_GradientVolume, vd.Compared, T, this->ResolvedStep(), m_UseOctree, iu.data(), iv.data(), workUnits);
      spinereg::detail::GaussianSmooth2D(iu.data(), nu, nv, m_XRaySmoothingSigma);
      spinereg::detail::GaussianSmooth2D(iv.data(), nu, nv, m_XRaySmoothingSigma);
      break;
    case ModeEnum::NormalizedVGC:
      this->SplatBuffers(vd, T, iu.data(), iv.data());
      spinereg::detail::GaussianSmooth2D(iu.data(), nu, nv, m_XRaySmoothingSigma);
      spinereg::detail::GaussianSmooth2D(iv.data(), nu, nv, m_XRaySmoothingSigma);
      break;
    default:
      break;
  }
  return ComputeGradientSimilarity(
    m_Similarity, iu.data(), iv.data(), vd.Cu.data(), vd.Cv.data(), nu, nv, m_PatternIntensitySigmaFactor);
}

VolumeGradientImageToImageMetric::MeasureType
VolumeGradientImageToImageMetric::EvaluateAt(const ParametersType & parameters, unsigned int workUnits) const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "Initialize() must be called before evaluating the metric");
  }
  ++m_NumberOfEvaluations;
  const unsigned wu = workUnits == 0 ? m_NumberOfWorkUnits : workUnits;
  auto           T = this->MakeTransformAt(parameters);
  double         sum = 0.0;
  for (const auto & vd : m_Views)
  {
    sum += this->ViewSimilarity(vd, T, wu);
  }
  return -sum / static_cast<double>(m_Views.size());
}

void
VolumeGradientImageToImageMetric::EvaluateVGCWithGradient(const ParametersType & parameters,
                                                          MeasureType &          value,
                                                          DerivativeType &       gradient) const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "Initialize() must be called before evaluating the metric");
  }
  if (m_Mode != ModeEnum::VGC)
  {
    itkExceptionMacro(<< "the analytic derivative exists only for VGC");
  }
  ++m_NumberOfEvaluations;
  auto           T = this->MakeTransformAt(parameters);
  const unsigned np = T->GetNumberOfParameters();
  gradient.SetSize(np);
  gradient.Fill(0.0);
  double sum = 0.0;
  for (const auto & vd : m_Views)
  {
    sum += this->SplatVGC(vd, T, gradient.data_block(), m_NumberOfWorkUnits);
  }
  const double f = -1.0 / static_cast<double>(m_Views.size());
  value = f * sum;
  for (unsigned k = 0; k < np; ++k)
  {
    gradient[k] *= f;
  }
}

VolumeGradientImageToImageMetric::MeasureType
VolumeGradientImageToImageMetric::GetValue() const
{
  if (!m_Transform)
  {
    itkExceptionMacro(<< "no transform set");
  }
  return this->EvaluateAt(m_Transform->GetParameters());
}

void
VolumeGradientImageToImageMetric::GetDerivative(DerivativeType & derivative) const
{
  MeasureType value;
  this->GetValueAndDerivative(value, derivative);
}

void
VolumeGradientImageToImageMetric::GetValueAndDerivative(MeasureType & value, DerivativeType & derivative) const
{
  if (!m_Transform)
  {
    itkExceptionMacro(<< "no transform set");
  }
  const ParametersType p = m_Transform->GetParameters();
  const unsigned       np = p.GetSize();
  if (m_Mode == ModeEnum::VGC)
  {
    this->EvaluateVGCWithGradient(p, value, derivative);
  }
  else
  {
    value = this->EvaluateAt(p);
    derivative.SetSize(np);
    for (unsigned k = 0; k < np; ++k)
    {
      double h = (k < 3 ? 1e-3 : 0.05);
      if (m_FiniteDifferenceSteps.GetSize() == np)
      {
        h = m_FiniteDifferenceSteps[k];
      }
      ParametersType a = p, b = p;
      a[k] += h;
      b[k] -= h;
      derivative[k] = (this->EvaluateAt(a) - this->EvaluateAt(b)) / (2.0 * h);
    }
  }
  // ITK v4 convention: the derivative is the negative gradient of the value.
  for (unsigned k = 0; k < np; ++k)
  {
    derivative[k] = -derivative[k];
  }
}

void
VolumeGradientImageToImageMetric::RenderViewGradients(unsigned int             view,
                                                      XRayImageType::Pointer & iu,
                                                      XRayImageType::Pointer & iv) const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "Initialize() must be called first");
  }
  const ViewData & vd = m_Views.at(view);
  const auto &     cmp = m_Mode == ModeEnum::VGC ? vd.View : vd.Compared;
  iu = cmp.AllocateImage();
  iv = cmp.AllocateImage();
  const unsigned nu = cmp.GetSize()[0], nv = cmp.GetSize()[1];
  switch (m_Mode)
  {
    case ModeEnum::VRT:
    {
      std::vector<float> drr(static_cast<size_t>(nu) * nv);
      spinereg::detail::RenderAttenuationDRR(
        m_GradientVolume->AttenuationImage, cmp, m_Transform, this->ResolvedStep(), drr.data(), m_NumberOfWorkUnits);
      spinereg::detail::GaussianSmooth2D(drr.data(), nu, nv, m_XRaySmoothingSigma);
      spinereg::detail::SobelGradient2D(drr.data(), nu, nv, iu->GetBufferPointer(), iv->GetBufferPointer());
      break;
    }
    case ModeEnum::VGR:
      spinereg::detail::RenderGradientImages(*m_GradientVolume,
                                             cmp,
                                             m_Transform,
                                             this->ResolvedStep(),
                                             m_UseOctree,
                                             iu->GetBufferPointer(),
                                             iv->GetBufferPointer(),
                                             m_NumberOfWorkUnits);
      break;
    case ModeEnum::VGC:
    {
      ViewData tmp;
      tmp.Compared = vd.View;
      this->SplatBuffers(tmp, m_Transform, iu->GetBufferPointer(), iv->GetBufferPointer());
      break;
    }
    case ModeEnum::NormalizedVGC:
      this->SplatBuffers(vd, m_Transform, iu->GetBufferPointer(), iv->GetBufferPointer());
      break;
  }
}

void
VolumeGradientImageToImageMetric::GetXRayGradients(unsigned int             view,
                                                   XRayImageType::Pointer & xu,
                                                   XRayImageType::Pointer & xv) const
{
  if (!m_Initialized)
  {
    itkExceptionMacro(<< "Initialize() must be called first");
  }
  const ViewData &           vd = m_Views.at(view);
  const bool                 full = m_Mode == ModeEnum::VGC;
  const auto &               cmp = full ? vd.View : vd.Compared;
  const std::vector<float> & a = full ? vd.Xu : vd.Cu;
  const std::vector<float> & b = full ? vd.Xv : vd.Cv;
  xu = cmp.AllocateImage();
  xv = cmp.AllocateImage();
  std::copy(a.begin(), a.end(), xu->GetBufferPointer());
  std::copy(b.begin(), b.end(), xv->GetBufferPointer());
}

VolumeGradientImageToImageMetric::NumberOfParametersType
VolumeGradientImageToImageMetric::GetNumberOfParameters() const
{
  return m_Transform ? m_Transform->GetNumberOfParameters() : 0;
}

VolumeGradientImageToImageMetric::NumberOfParametersType
VolumeGradientImageToImageMetric::GetNumberOfLocalParameters() const
{
  return this->GetNumberOfParameters();
}

void
VolumeGradientImageToImageMetric::SetParameters(ParametersType & params)
{
  if (!m_Transform)
  {
    itkExceptionMacro(<< "no transform set");
  }
  m_Transform->SetParameters(params);
}

const VolumeGradientImageToImageMetric::ParametersType &
VolumeGradientImageToImageMetric::GetParameters() const
{
  if (!m_Transform)
  {
    itkExceptionMacro(<< "no transform set");
  }
  return m_Transform->GetParameters();
}

void
VolumeGradientImageToImageMetric::UpdateTransformParameters(const DerivativeType & derivative,
                                                            ParametersValueType    factor)
{
  if (!m_Transform)
  {
    itkExceptionMacro(<< "no transform set");
  }
  m_Transform->UpdateTransformParameters(derivative, factor);
}

void
VolumeGradientImageToImageMetric::PrintSelf(std::ostream & os, Indent indent) const
{
  Superclass::PrintSelf(os, indent);
  os << indent << "Mode: " << ModeToString(m_Mode) << std::endl;
  os << indent << "Similarity: " << GradientSimilarityToString(m_Similarity) << std::endl;
  os << indent << "StepLength: " << m_StepLength << std::endl;
  os << indent << "UseOctree: " << m_UseOctree << std::endl;
  os << indent << "XRaySmoothingSigma: " << m_XRaySmoothingSigma << std::endl;
  os << indent << "DetectorShrinkFactor: " << m_DetectorShrinkFactor << std::endl;
  os << indent << "NumberOfWorkUnits: " << m_NumberOfWorkUnits << std::endl;
  os << indent << "NumberOfViews: " << m_Views.size() << std::endl;
}

} // namespace itk
