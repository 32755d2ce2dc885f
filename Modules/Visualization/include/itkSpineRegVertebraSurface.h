/*=========================================================================
 *
 *  SpineReg: spine CT to intraoperative image registration for ITK.
 *  Licensed under the Apache License, Version 2.0.
 *
 *=========================================================================*/
#ifndef itkSpineRegVertebraSurface_h
#define itkSpineRegVertebraSurface_h

#include "SpineRegVisualizationExport.h"
#include "itkSpineRegTypes.h"
#include "itkTransform.h"

#include <array>
#include <string>
#include <vector>

namespace itk
{
namespace spinereg
{
/** A closed triangle mesh in physical space (mm): what the surface of one
 * labelled vertebra becomes. Triangles are oriented outwards (right-handed
 * vertex order seen from outside), so ComputeEnclosedVolume() is positive.
 * Plain data: no VTK in the interface.
 * \ingroup SpineRegVisualization */
struct SurfaceMesh
{
  /** Vertex positions (mm), in the space the mesh was last mapped to. */
  std::vector<Point<double, 3>> Points;
  /** Vertex indices of each triangle. */
  std::vector<std::array<SizeValueType, 3>> Triangles;
  /** The label the surface was extracted from (0 if none). */
  int Label{ 0 };
};

/** Settings of ExtractLabelSurface().
 * \ingroup SpineRegVisualization */
struct SurfaceExtractionOptions
{
  /** Windowed-sinc smoothing iterations (0 = none). */
  unsigned int SmoothingIterations{ 20 };
  /** Windowed-sinc pass band in (0, 2]; smaller smooths more. */
  double SmoothingPassBand{ 0.05 };
  /** Fraction of triangles the quadric decimation removes, in [0, 1) (0 = none). */
  double DecimationTargetReduction{ 0.5 };
};

/** The surface of one label of a label map, in the label map's physical space
 * (origin, spacing and direction honoured): discrete flying edges on the
 * label's bounding box (padded by one voxel, so the surface is closed),
 * windowed-sinc smoothing (boundary and feature edges kept, normalised
 * coordinates), quadric decimation.
 * \param labels the label map (VerSe values L1 = 20 .. L5 = 24 for the phantom).
 * \param label the label value to extract.
 * \param options smoothing and decimation.
 * Throws an itk::ExceptionObject for a null or empty label map or an absent label. */
SpineRegVisualization_EXPORT SurfaceMesh
ExtractLabelSurface(const LabelImageType *           labels,
                    int                              label,
                    const SurfaceExtractionOptions & options = SurfaceExtractionOptions());

/** ExtractLabelSurface() for every non-zero label, sorted by label value. */
SpineRegVisualization_EXPORT std::vector<SurfaceMesh>
                             ExtractVertebraSurfaces(const LabelImageType *           labels,
                                                     const SurfaceExtractionOptions & options = SurfaceExtractionOptions());

/** Maps every vertex through `pointMap` (triangles and label kept).
 * \param mesh the input. \param pointMap any 3D point transform; throws if null. */
SpineRegVisualization_EXPORT SurfaceMesh
TransformSurface(const SurfaceMesh & mesh, const Transform<double, 3, 3> * pointMap);

/** Places a CT-space surface in the intraoperative world where a registration
 * result puts it: SpineReg results map world to CT (p_ct = T(p_world)), so
 * every vertex goes through the inverse of `worldToCT`.
 * \param ctSurface surface in CT physical space. \param worldToCT the result (rigid). */
SpineRegVisualization_EXPORT SurfaceMesh
SurfaceToWorld(const SurfaceMesh & ctSurface, const RigidTransformType * worldToCT);

/** Total triangle area (mm^2). */
SpineRegVisualization_EXPORT double
ComputeSurfaceArea(const SurfaceMesh & mesh);

/** Volume enclosed by a closed, outward-oriented mesh (mm^3; divergence theorem). */
SpineRegVisualization_EXPORT double
ComputeEnclosedVolume(const SurfaceMesh & mesh);

/** Centroid of the vertices (mm). Throws on an empty mesh. */
SpineRegVisualization_EXPORT Point<double, 3>
                             ComputeVertexCentroid(const SurfaceMesh & mesh);

/** Writes the mesh as VTK XML poly data (.vtp, with the label as field data
 * "Label") or binary STL (.stl), chosen by the extension, atomically (a
 * temporary file renamed into place). Throws on another extension, an empty
 * mesh or a write failure. */
SpineRegVisualization_EXPORT void
WriteSurface(const SurfaceMesh & mesh, const std::string & fileName);

} // namespace spinereg
} // namespace itk

#endif
