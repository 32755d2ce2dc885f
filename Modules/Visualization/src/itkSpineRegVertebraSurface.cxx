/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#include "itkSpineRegVertebraSurface.h"
#include "itkSpineRegSurfaceMeshVTK.h"
#include "itkSpineRegIO.h"
#include "itkSpineRegLabelUtilities.h"
#include "itkSpineRegRigidPose.h"

#include <vtkCellArray.h>
#include <vtkDiscreteFlyingEdges3D.h>
#include <vtkFieldData.h>
#include <vtkImageData.h>
#include <vtkIntArray.h>
#include <vtkNew.h>
#include <vtkPointData.h>
#include <vtkPoints.h>
#include <vtkPolyData.h>
#include <vtkQuadricDecimation.h>
#include <vtkSTLWriter.h>
#include <vtkSmartPointer.h>
#include <vtkTriangleFilter.h>
#include <vtkUnsignedCharArray.h>
#include <vtkWindowedSincPolyDataFilter.h>
#include <vtkXMLPolyDataWriter.h>

#include <algorithm>
#include <cmath>

namespace itk
{
namespace spinereg
{
namespace
{
/** Signed volume of a triangle mesh (divergence theorem). */
double
signedVolume(const SurfaceMesh & m)
{
  double v = 0.0;
  for (const auto & t : m.Triangles)
  {
    const auto & a = m.Points[t[0]];
    const auto & b = m.Points[t[1]];
    const auto & c = m.Points[t[2]];
    v += a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0]);
  }
  return v / 6.0;
}

void
orientOutwards(SurfaceMesh & m)
{
  if (signedVolume(m) < 0.0)
  {
    for (auto & t : m.Triangles)
    {
      std::swap(t[1], t[2]);
    }
  }
}

} // namespace

vtkSmartPointer<vtkPolyData>
SurfaceMeshToPolyData(const SurfaceMesh & m)
{
  vtkNew<vtkPoints> points;
  points->SetDataTypeToDouble();
  points->SetNumberOfPoints(static_cast<vtkIdType>(m.Points.size()));
  for (size_t k = 0; k < m.Points.size(); ++k)
  {
    points->SetPoint(static_cast<vtkIdType>(k), m.Points[k][0], m.Points[k][1], m.Points[k][2]);
  }
  vtkNew<vtkCellArray> cells;
  for (const auto & t : m.Triangles)
  {
    const vtkIdType ids[3] = { static_cast<vtkIdType>(t[0]),
                               static_cast<vtkIdType>(t[1]),
                               static_cast<vtkIdType>(t[2]) };
    cells->InsertNextCell(3, ids);
  }
  auto poly = vtkSmartPointer<vtkPolyData>::New();
  poly->SetPoints(points);
  poly->SetPolys(cells);
  return poly;
}

SurfaceMesh
ExtractLabelSurface(const LabelImageType * labels, int label, const SurfaceExtractionOptions & options)
{
  if (!labels || labels->GetBufferedRegion().GetNumberOfPixels() == 0)
  {
    itkGenericExceptionMacro(<< "ExtractLabelSurface: the label map is null or empty");
  }
  if (!(options.SmoothingPassBand > 0.0 && options.SmoothingPassBand <= 2.0))
  {
    itkGenericExceptionMacro(<< "ExtractLabelSurface: SmoothingPassBand must be in (0, 2]");
  }
  if (!(options.DecimationTargetReduction >= 0.0 && options.DecimationTargetReduction < 1.0))
  {
    itkGenericExceptionMacro(<< "ExtractLabelSurface: DecimationTargetReduction must be in [0, 1)");
  }
  const LabelInfo info = GetLabelInfo(labels, label); // throws if absent
  const auto      region = labels->GetBufferedRegion();
  const auto      size = region.GetSize();
  const auto      start = region.GetIndex();

  // Binary mask of the label on its bounding box padded by one voxel (zeros
  // beyond the image), in index coordinates: flying edges works in index
  // space and the vertices are mapped through the image geometry afterwards,
  // so origin, spacing and direction (which VTK 9.1's filters ignore) are honoured.
  long lo[3], dims[3];
  for (unsigned d = 0; d < 3; ++d)
  {
    lo[d] = info.LowerIndex[d] - 1;
    dims[d] = info.UpperIndex[d] - info.LowerIndex[d] + 3;
  }
  vtkNew<vtkImageData> mask;
  mask->SetDimensions(static_cast<int>(dims[0]), static_cast<int>(dims[1]), static_cast<int>(dims[2]));
  mask->SetOrigin(static_cast<double>(lo[0]), static_cast<double>(lo[1]), static_cast<double>(lo[2]));
  mask->SetSpacing(1.0, 1.0, 1.0);
  mask->AllocateScalars(VTK_UNSIGNED_CHAR, 1);
  auto *                 q = static_cast<unsigned char *>(mask->GetScalarPointer());
  const LabelPixelType * p = labels->GetBufferPointer();
  for (long z = 0; z < dims[2]; ++z)
  {
    for (long y = 0; y < dims[1]; ++y)
    {
      for (long x = 0; x < dims[0]; ++x)
      {
        const long ix = lo[0] + x - start[0], iy = lo[1] + y - start[1], iz = lo[2] + z - start[2];
        const bool inside = ix >= 0 && iy >= 0 && iz >= 0 && ix < long(size[0]) && iy < long(size[1]) &&
                            iz < long(size[2]) && p[(iz * size[1] + iy) * size[0] + ix] == label;
        q[(z * dims[1] + y) * dims[0] + x] = inside ? 1 : 0;
      }
    }
  }

  vtkNew<vtkDiscreteFlyingEdges3D> edges;
  edges->SetInputData(mask);
  edges->SetValue(0, 1.0);
  edges->ComputeNormalsOff();
  edges->ComputeGradientsOff();
  edges->ComputeScalarsOff();
  vtkNew<vtkTriangleFilter> triangles;
  triangles->SetInputConnection(edges->GetOutputPort());
  vtkAlgorithmOutput * last = triangles->GetOutputPort();

  vtkNew<vtkWindowedSincPolyDataFilter> smoother;
  if (options.SmoothingIterations > 0)
  {
    smoother->SetInputConnection(last);
    smoother->SetNumberOfIterations(options.SmoothingIterations);
    smoother->SetPassBand(options.SmoothingPassBand);
    smoother->BoundarySmoothingOff();
    smoother->FeatureEdgeSmoothingOff();
    smoother->NonManifoldSmoothingOn();
    smoother->NormalizeCoordinatesOn();
    last = smoother->GetOutputPort();
  }
  vtkNew<vtkQuadricDecimation> decimate;
  if (options.DecimationTargetReduction > 0.0)
  {
    decimate->SetInputConnection(last);
    decimate->SetTargetReduction(options.DecimationTargetReduction);
    decimate->VolumePreservationOn();
    last = decimate->GetOutputPort();
  }
  vtkNew<vtkTriangleFilter> final;
  final->SetInputConnection(last);
  final->Update();
  vtkPolyData * poly = final->GetOutput();
  if (poly->GetNumberOfPolys() == 0)
  {
    itkGenericExceptionMacro(<< "ExtractLabelSurface: label " << label << " gave no surface");
  }

  SurfaceMesh mesh;
  mesh.Label = label;
  mesh.Points.resize(static_cast<size_t>(poly->GetNumberOfPoints()));
  for (vtkIdType k = 0; k < poly->GetNumberOfPoints(); ++k)
  {
    double x[3];
    poly->GetPoint(k, x);
    ContinuousIndex<double, 3> ci;
    for (unsigned d = 0; d < 3; ++d)
    {
      ci[d] = x[d];
    }
    labels->TransformContinuousIndexToPhysicalPoint(ci, mesh.Points[static_cast<size_t>(k)]);
  }
  vtkCellArray * polys = poly->GetPolys();
  polys->InitTraversal();
  vtkIdType         n = 0;
  const vtkIdType * ids = nullptr;
  while (polys->GetNextCell(n, ids))
  {
    if (n == 3)
    {
      mesh.Triangles.push_back({ { static_cast<SizeValueType>(ids[0]),
                                   static_cast<SizeValueType>(ids[1]),
                                   static_cast<SizeValueType>(ids[2]) } });
    }
  }
  orientOutwards(mesh);
  return mesh;
}

std::vector<SurfaceMesh>
ExtractVertebraSurfaces(const LabelImageType * labels, const SurfaceExtractionOptions & options)
{
  std::vector<SurfaceMesh> out;
  for (const auto & info : ComputeLabelInfo(labels))
  {
    out.push_back(ExtractLabelSurface(labels, info.Label, options));
  }
  return out;
}

SurfaceMesh
TransformSurface(const SurfaceMesh & mesh, const Transform<double, 3, 3> * pointMap)
{
  if (!pointMap)
  {
    itkGenericExceptionMacro(<< "TransformSurface: null transform");
  }
  SurfaceMesh out = mesh;
  for (auto & p : out.Points)
  {
    p = pointMap->TransformPoint(p);
  }
  orientOutwards(out); // a reflection would turn the triangles inside out
  return out;
}

SurfaceMesh
SurfaceToWorld(const SurfaceMesh & ctSurface, const RigidTransformType * worldToCT)
{
  if (!worldToCT)
  {
    itkGenericExceptionMacro(<< "SurfaceToWorld: null transform");
  }
  auto ctToWorld = InvertRigid(worldToCT);
  return TransformSurface(ctSurface, ctToWorld);
}

double
ComputeSurfaceArea(const SurfaceMesh & m)
{
  double area = 0.0;
  for (const auto & t : m.Triangles)
  {
    const auto u = m.Points[t[1]] - m.Points[t[0]];
    const auto v = m.Points[t[2]] - m.Points[t[0]];
    area += 0.5 * CrossProduct(u, v).GetNorm();
  }
  return area;
}

double
ComputeEnclosedVolume(const SurfaceMesh & m)
{
  return signedVolume(m);
}

Point<double, 3>
ComputeVertexCentroid(const SurfaceMesh & m)
{
  if (m.Points.empty())
  {
    itkGenericExceptionMacro(<< "ComputeVertexCentroid: empty mesh");
  }
  Point<double, 3> c;
  c.Fill(0.0);
  for (const auto & p : m.Points)
  {
    for (unsigned d = 0; d < 3; ++d)
    {
      c[d] += p[d] / m.Points.size();
    }
  }
  return c;
}

void
WriteSurface(const SurfaceMesh & mesh, const std::string & fileName)
{
  if (mesh.Points.empty() || mesh.Triangles.empty())
  {
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": the surface is empty");
  }
  auto endsWith = [&](const std::string & e) {
    return fileName.size() >= e.size() && fileName.compare(fileName.size() - e.size(), e.size(), e) == 0;
  };
  const bool vtp = endsWith(".vtp"), stl = endsWith(".stl");
  if (!vtp && !stl)
  {
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\": surfaces are written as .vtp or .stl");
  }
  auto              poly = SurfaceMeshToPolyData(mesh);
  const std::string tmp = TemporarySiblingName(fileName);
  int               ok = 0;
  if (vtp)
  {
    vtkNew<vtkIntArray> label;
    label->SetName("Label");
    label->InsertNextValue(mesh.Label);
    poly->GetFieldData()->AddArray(label);
    vtkNew<vtkXMLPolyDataWriter> writer;
    writer->SetInputData(poly);
    writer->SetFileName(tmp.c_str());
    writer->SetDataModeToBinary();
    ok = writer->Write();
  }
  else
  {
    vtkNew<vtkSTLWriter> writer;
    writer->SetInputData(poly);
    writer->SetFileName(tmp.c_str());
    writer->SetFileTypeToBinary();
    ok = writer->Write();
  }
  if (!ok)
  {
    std::remove(tmp.c_str());
    itkGenericExceptionMacro(<< "cannot write \"" << fileName << "\"");
  }
  CommitTemporaryFile(tmp, fileName);
}

} // namespace spinereg
} // namespace itk
